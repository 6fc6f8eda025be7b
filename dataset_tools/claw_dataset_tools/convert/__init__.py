"""claw-convert-ssv2 and claw-convert-videos: their CLIs, input readers and the shared conversion engine."""
