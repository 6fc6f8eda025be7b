"""lerobot_claw: the CLAW latent action model and diffusion world model in pure torch."""

from .adversarial import adversarial_weight, grad_reverse
from .claw import CLAW
from .fdm import DeterministicFDM
from .lam import LatentActionModel
from .metrics import effective_rank, mean_pairwise_cosine, psnr
from .planner import CEMResult, mpc_cem, nearest_neighbour_actions, run_mpc
from .presets import PRESETS, build_claw
from .probes import (
    chance_action_error,
    cross_validated_ridge,
    episode_folds,
    episode_split,
    nearest_neighbour_action_error,
    out_of_fold_r2,
    pca_apply,
    pca_fit,
    pixel_difference_features,
    r2_score,
    ridge_predict,
    ridge_probe,
)
from .runtime import keep_freed_memory
from .sampler import SAMPLERS, network_calls, probability_flow_sample, sample, sample_from_generator
from .transformer import set_attention_kernel
from .uvit import UViT, structured_causal_mask
from .vae_lam import VariationalLAM
from .vpsde import VPSDE
from .vq import QuantizedLAM, VectorQuantizer
from .zonly_decoder import other_pair_index, score_zonly_decoder, train_zonly_decoder

__all__ = [
    "CLAW",
    "PRESETS",
    "SAMPLERS",
    "VPSDE",
    "CEMResult",
    "DeterministicFDM",
    "LatentActionModel",
    "QuantizedLAM",
    "UViT",
    "VariationalLAM",
    "VectorQuantizer",
    "adversarial_weight",
    "build_claw",
    "chance_action_error",
    "cross_validated_ridge",
    "effective_rank",
    "episode_folds",
    "episode_split",
    "grad_reverse",
    "keep_freed_memory",
    "mean_pairwise_cosine",
    "mpc_cem",
    "nearest_neighbour_action_error",
    "nearest_neighbour_actions",
    "network_calls",
    "other_pair_index",
    "out_of_fold_r2",
    "pca_apply",
    "pca_fit",
    "pixel_difference_features",
    "probability_flow_sample",
    "psnr",
    "r2_score",
    "ridge_predict",
    "ridge_probe",
    "run_mpc",
    "sample",
    "sample_from_generator",
    "score_zonly_decoder",
    "set_attention_kernel",
    "structured_causal_mask",
    "train_zonly_decoder",
]
