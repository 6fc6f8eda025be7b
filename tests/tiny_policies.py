"""The tiny ACT dimensions the claw_act tests share, as config kwargs and as lerobot-train flags."""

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
