"""The `claw_latent_bc` policy: a latent-action behaviour cloner for the lookup benchmarks."""
