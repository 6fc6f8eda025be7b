"""`claw-demo`: the paper's Table 3 pipeline end to end on the simulated UR5 (cli, stage list, presets, report)."""
