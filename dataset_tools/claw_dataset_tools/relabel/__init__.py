"""claw-relabel: its CLI and the library that labels a LeRobotDataset with CLAW latent actions."""
