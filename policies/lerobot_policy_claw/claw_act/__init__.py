"""The `claw_act` policy: ACT pretrained on latent actions, then fine-tuned on robot actions."""
