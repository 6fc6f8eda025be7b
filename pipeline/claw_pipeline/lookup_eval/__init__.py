"""`claw-lookup-eval`: latent behaviour cloning plus nearest-neighbour action lookup, scored in the env."""
