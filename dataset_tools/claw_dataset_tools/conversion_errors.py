"""The two errors of the conversion engine (`claw-convert-ssv2`, `claw-convert-videos`)."""


class ConversionError(Exception):
    """A problem with the command line or the output folder; the message names the flag/file and the fix."""


class WorkerDied(Exception):
    """A part writer process died (killed, out of memory); the journaled parts are safe, rerun to resume."""
