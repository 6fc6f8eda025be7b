"""The `claw` policy: the CLAW latent action model trained jointly with its diffusion world model."""
