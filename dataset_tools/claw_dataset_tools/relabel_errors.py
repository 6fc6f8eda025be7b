"""The error claw-relabel raises for bad input."""


class RelabelError(ValueError):
    """Bad input to the relabel: the message names the flag or file and the fix."""
