"""claw-diagnose: the leakage and latent meters of a trained checkpoint, and its action and z-only probes."""
