"""The tiny CLAW and ACT dimensions the tests share, as config kwargs and as lerobot-train flags."""

# The small preset shrunk to one LAM block and the shallowest U-ViT: model time well under a second.
TINY_CLAW_KW = dict(
    preset="small",
    lam_dim=32,
    lam_depth=1,
    lam_heads=2,
    wm_dim=32,
    wm_depth=2,
    wm_heads=2,
)

TINY_ACT_KW = dict(
    dim_model=32,
    dim_feedforward=64,
    n_heads=2,
    n_encoder_layers=1,
    n_decoder_layers=1,
    n_vae_encoder_layers=1,
    chunk_size=4,
    n_action_steps=4,
    pretrained_backbone_weights=None,
)


def policy_flags(kwargs: dict) -> list[str]:
    """`--policy.<key>=<value>` flags (None spelled `null`, as draccus wants)."""
    return [f"--policy.{k}={'null' if v is None else v}" for k, v in kwargs.items()]


TINY_ACT_FLAGS = policy_flags(TINY_ACT_KW)
TINY_CLAW_FLAGS = policy_flags(TINY_CLAW_KW)
