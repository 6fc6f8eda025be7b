"""`claw-paper-eval`: the paper's Tables 1, 2 and 7; one subpackage per table (stages, presets, report)."""
