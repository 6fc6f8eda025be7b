"""`claw-viz`: Rerun recordings of episodes, imagination, latent transfer, retrieval, policy rollouts, plans."""
