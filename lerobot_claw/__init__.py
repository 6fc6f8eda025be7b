"""lerobot_claw: the CLAW latent action model and diffusion world model in pure torch."""

from .adversarial import adversarial_weight, grad_reverse
from .claw import CLAW
from .lam import LatentActionModel
from .metrics import effective_rank, mean_pairwise_cosine, psnr
from .planner import CEMResult, mpc_cem, nearest_neighbour_actions, run_mpc
from .presets import PRESETS, build_claw
from .runtime import keep_freed_memory
from .sampler import probability_flow_sample, sample_from_generator
from .transformer import set_attention_kernel
from .uvit import UViT, structured_causal_mask
from .vpsde import VPSDE

__all__ = [
    "CLAW",
    "PRESETS",
    "VPSDE",
    "CEMResult",
    "LatentActionModel",
    "UViT",
    "adversarial_weight",
    "build_claw",
    "effective_rank",
    "grad_reverse",
    "keep_freed_memory",
    "mean_pairwise_cosine",
    "mpc_cem",
    "nearest_neighbour_actions",
    "probability_flow_sample",
    "psnr",
    "run_mpc",
    "sample_from_generator",
    "set_attention_kernel",
    "structured_causal_mask",
]
