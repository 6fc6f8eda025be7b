"""Table 1 of `claw-paper-eval`: latent behaviour cloning with nearest-neighbour action lookup."""
