"""Configuration of the `claw` policy type: the CLAW latent action world model inside LeRobot.

Imported by every `lerobot-*` CLI at start-up (through the plugin `__init__`), so this module imports
no model code: the preset table of `lerobot_claw` is read lazily, when a config is built.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import ConstantWithWarmupSchedulerConfig

# Mirrors lerobot_claw.transformer.INIT_SCHEMES (kept here so this module imports no model code;
# tests/test_claw_policy.py checks the two agree).
INIT_SCHEMES = ("mimetic", "vit")
# Likewise for lerobot_claw.lam.LAM_TOKENS, uvit.ACTION_CONDITIONING and claw.TARGETS.
LAM_TOKENS = ("separate", "fusion")
LATENT_NORMS = ("l2", "batch_l2")
ACTION_CONDITIONING = ("token", "adaln")
DIFFUSION_TARGETS = ("frame", "residual")
PREDICTIONS = ("eps", "v")
LOSS_WEIGHTINGS = ("none", "min_snr")
SAMPLERS = ("euler", "ddim", "heun", "dpmpp_2m")  # lerobot_claw.sampler.SAMPLERS
# What is trained (docs/reference/model.md, "Baselines: LAPO and AdaWorld"): the paper's CLAW, or a baseline.
OBJECTIVES = ("claw", "lapo", "adaworld")

# Fields filled from the preset when left at None, so `--policy.preset=small --policy.wm_depth=4`
# takes the small preset and still honours the explicit override. Keys: ClawConfig field names.
ARCHITECTURE_FIELDS = (
    "image_size",
    "patch_size",
    "latent_dim",
    "max_action_tokens",
    "num_action_tokens",
    "lam_dim",
    "lam_depth",
    "lam_heads",
    "wm_dim",
    "wm_depth",
    "wm_heads",
    "mlp_ratio",
)
TRAINING_FIELDS = ("optimizer_warmup_steps", "adversarial_steps")


class ClawConfigError(Exception):
    """An inconsistent `claw` config value, raised while the config is built.

    Deliberately not a ValueError: draccus turns a ValueError from `__post_init__` into
    "Couldn't instantiate class ClawConfig" and drops the message that names the flag and the fix.
    """


# The paper's schedule lengths (supplement Table "Training and model configuration"); the small
# preset shortens them so a few-minute CPU run gets past the warm-up and sees δ rise.
TRAINING_PRESETS: dict[str, dict[str, int]] = {
    "paper": {"optimizer_warmup_steps": 5000, "adversarial_steps": 100_000},
    "small": {"optimizer_warmup_steps": 50, "adversarial_steps": 2000},
}


def preset_values(name: str) -> dict[str, int | float]:
    """Every preset-driven field of `ClawConfig` for the preset `name` (`paper` | `small`)."""
    from lerobot_claw import PRESETS  # lazy: keeps the plugin import free of model code

    if name not in PRESETS or name not in TRAINING_PRESETS:
        known = sorted(set(PRESETS) & set(TRAINING_PRESETS))
        raise ClawConfigError(f"--policy.preset={name!r} is not a known preset; choose one of {known}")
    arch = PRESETS[name]
    values: dict[str, int | float] = {
        "image_size": arch["image_size"],
        "patch_size": arch["patch_size"],
        "latent_dim": arch["latent_dim"],
        "max_action_tokens": arch["max_actions"],
        "num_action_tokens": arch["max_actions"],
        "lam_dim": arch["lam_dim"],
        "lam_depth": arch["lam_depth"],
        "lam_heads": arch["lam_heads"],
        "wm_dim": arch["wm_dim"],
        "wm_depth": arch["wm_depth"],
        "wm_heads": arch["wm_heads"],
        "mlp_ratio": arch.get("mlp_ratio", 4.0),
    }
    values.update(TRAINING_PRESETS[name])
    return values


@PreTrainedConfig.register_subclass("claw")
@dataclass
class ClawConfig(PreTrainedConfig):
    """CLAW: a ViT latent action model trained jointly with a U-ViT diffusion world model.

    The defaults are the paper's configuration (supplement, Table "Training and model
    configuration"); `--policy.preset=small` selects the CPU-sized preset. Every field marked
    *preset* defaults to None and is filled from the preset, so explicit values always win.
    Training needs only a camera: no action column. Batch size is the training loop's flag
    (`--batch_size=512` in the paper).

    Args:
        objective: What is trained: `claw` (the paper's method: unit-norm LAM + diffusion world
            model, adversarial z-only pass unless `adversarial=false`, the "No Adv." row), `lapo`
            (VQ latent, deterministic forward-dynamics world model, MSE; no adversarial pass) or
            `adaworld` (β-VAE LAM; stage 1 with a deterministic decoder, stage 2 a diffusion world
            model on the frozen stage-1 LAM's posterior means). docs/reference/model.md, "Baselines: LAPO and AdaWorld".
        vq_groups / vq_codebook_size / vq_commitment / vq_decay: `lapo`'s quantiser: the latent is
            cut into `vq_groups` codes of latent_dim / vq_groups dims, each from its own codebook of
            `vq_codebook_size` EMA-updated entries; commitment weight and EMA decay (LAPO: 16-dim
            codes, 64 entries, 0.05, 0.999).
        vae_beta: `adaworld`'s KL weight β (KL summed over latent dims, per-pixel MSE decoder loss).
        adaworld_stage: 1 (LAM + deterministic decoder) or 2 (diffusion world model on the frozen
            LAM); None = 2 when `lam_path` is given, else 1.
        lam_path: `adaworld` stage 2: the stage-1 `pretrained_model` folder whose LAM is loaded
            (from its model.safetensors) and frozen.
        preset: `paper` or `small`; fills every field left at None below.
        image_key: Camera the model trains on; None picks the first camera of the dataset.
        image_size: *preset* Side of the square model resolution (paper 64); the processor resizes.
        patch_size: *preset* Patch side for both the LAM and the world model (paper 4).
        latent_dim: *preset* Dimension n of the unit-norm latent action (paper 32).
        max_action_tokens: *preset* Most action tokens the world model takes in one pass (paper 4).
        num_action_tokens: *preset* c, the transitions per training sample (≤ max_action_tokens).
        frame_stride: Frames between o_i and o_{i+1} in the dataset (1 = consecutive frames).
        lam_dim / lam_depth / lam_heads: *preset* LAM ViT width, depth, heads (paper 512 / 8 / 8).
        wm_dim / wm_depth / wm_heads: *preset* U-ViT width, depth, heads (paper 512 / 12 / 8).
        mlp_ratio: *preset* Transformer MLP hidden width over model width (4, as in ViT / U-ViT).
        init_scheme: Weight init of both networks (not in the paper): `mimetic` (xavier linears,
            W_q = W_k and W_o W_v = -I attention, unit-scale spatial embedding; learns o_i-copying and
            motion far sooner at small scale, docs/reference/model.md) or `vit` (truncated-normal 0.02, U-ViT's).
        lam_tokens: LAM token layout (not in the paper's default): `separate` (the paper: one token
            per patch and frame) or `fusion` (one token per patch location from both frames' patches
            and their difference; reads motion far sooner at CPU scale, docs/reference/model.md).
        lam_latent_norm: `l2` (the paper: z = h / ‖h‖) or `batch_l2` (h standardised per dimension
            over the batch, BatchNorm without affine, then ℓ2: z cannot collapse to one direction).
        lam_spatial_position: False leaves the LAM's spatial positional embedding out (a LAM that
            sees how things move at each place but not where; not in the paper).
        wm_action_conditioning: How z enters the world model: `token` (the paper: in-context action
            tokens) or `adaln` (the tokens plus a zero-initialised per-frame adaLN modulation).
        diffusion_target: What the world model diffuses: `frame` (the paper: x_{i+k}) or `residual`
            ((x_{i+k} - o_i) / residual_scale; predictions add o_i back).
        residual_scale: Divisor of the residual target (about the change's pixel std; 0.1 in [-1, 1]).
        prediction: What the world model outputs: `eps` (the paper: ε) or `v` (v = sqrt(ᾱ) ε - σ x0;
            its loss weighs the x0 error by 1 + SNR, so at high noise the world model learns like a
            deterministic decoder from (o_i, z); docs/reference/model.md).
        loss_weighting: `none` (the paper's plain ε-MSE) or `min_snr` (Min-SNR-γ per-sample weights).
        min_snr_gamma: γ of `min_snr`.
        beta_0 / beta_1: VP-SDE linear β schedule end points (paper 0.1 / 20).
        num_sampling_steps: Steps of the probability-flow ODE sampler (paper: 50 Euler steps).
        sampler: The ODE solver of every prediction and rollout: `euler` (the paper's; N+1 network
            calls for N steps, the final denoise included), `ddim` (first-order exponential
            integrator, N+1), `heun` (2nd order, 2N+1) or `dpmpp_2m` (DPM-Solver++(2M), multistep
            2nd order, N+1); the last three step uniformly in log-SNR. `--policy.sampler=dpmpp_2m
            --policy.num_sampling_steps=9` is 10 network calls per chunk (docs/reference/model.md "Fast sampler").
        adversarial: Adversarial latent regularisation; False is the paper's "No Adv." ablation
            (objective `claw` only: the baselines never run the adversarial pass).
        adversarial_gamma: γ of the sigmoidal δ schedule (paper 10).
        adversarial_cap: Upper bound of δ (paper 0.999).
        adversarial_steps: *preset* n_steps of the δ schedule; set it to `--steps` (paper 100k).
        adversarial_start_step: δ stays 0 before this step (the z-only pass still trains the world
            model), then the schedule runs over `adversarial_steps` (paper 0: from the first step).
        lam_shift: Not in the paper (0 = off, the paper). From `lam_shift_start_step` on, the LAM sees
            each training clip translated by one random offset of up to this many pixels (the world
            model keeps the frames as they are): the motion survives, its place does not, so the
            next absolute position cannot leak into z (docs/reference/model.md, "The CPU recipe's options"; docs/log/2026-12-16-latent-action-recipe.md, "Latents that carry the
            action"; lerobot_claw.lam_view). Inference is never shifted.
        lam_shift_start_step: Training step from which `lam_shift` applies: the world model first
            learns to use z at all (z then carries where the arm ends up), then the shift leaves z
            only the motion.
        optimizer_lr / optimizer_weight_decay / optimizer_betas / optimizer_eps: AdamW (paper
            3e-4 / 0.03 / (0.99, 0.99); eps is PyTorch's default).
        optimizer_grad_clip_norm: Global gradient-norm clip (not in the paper; 1.0, see docs/reference/claw.md).
        optimizer_warmup_steps: *preset* Linear LR warm-up, then constant (paper 5,000 warm-up steps;
            its "customized" scheduler is unspecified, see docs/reference/claw.md).
        diagnostics_freq: Every how many steps the sampling-based meters run in `forward` (0 = never).
        diagnostics_num_samples: Samples of the batch the sampling-based meters use.
        diagnostics_num_steps: ODE steps of the sampling-based meters during training.
        diagnostics_seed: Seed of the meters' noise, so successive measurements are comparable.
    """

    preset: str = "paper"
    objective: str = "claw"

    # Inputs.
    image_key: str | None = None
    image_size: int | None = None
    patch_size: int | None = None
    frame_stride: int = 1

    # Architecture (None = from the preset).
    latent_dim: int | None = None
    max_action_tokens: int | None = None
    num_action_tokens: int | None = None
    lam_dim: int | None = None
    lam_depth: int | None = None
    lam_heads: int | None = None
    wm_dim: int | None = None
    wm_depth: int | None = None
    wm_heads: int | None = None
    mlp_ratio: float | None = None
    init_scheme: str = "mimetic"
    lam_tokens: str = "separate"
    lam_latent_norm: str = "l2"
    lam_spatial_position: bool = True
    wm_action_conditioning: str = "token"

    # Diffusion.
    diffusion_target: str = "frame"
    residual_scale: float = 0.1
    prediction: str = "eps"
    loss_weighting: str = "none"
    min_snr_gamma: float = 5.0
    beta_0: float = 0.1
    beta_1: float = 20.0
    num_sampling_steps: int = 50
    sampler: str = "euler"

    # Adversarial latent regularisation.
    adversarial: bool = True
    adversarial_gamma: float = 10.0
    adversarial_cap: float = 0.999
    adversarial_steps: int | None = None
    adversarial_start_step: int = 0
    lam_shift: int = 0
    lam_shift_start_step: int = 0

    # Baselines (objective lapo / adaworld).
    vq_groups: int = 2
    vq_codebook_size: int = 64
    vq_commitment: float = 0.05
    vq_decay: float = 0.999
    vae_beta: float = 2e-4
    adaworld_stage: int | None = None
    lam_path: str | None = None

    # Training.
    optimizer_lr: float = 3e-4
    optimizer_weight_decay: float = 0.03
    optimizer_betas: tuple[float, float] = (0.99, 0.99)
    optimizer_eps: float = 1e-8
    optimizer_grad_clip_norm: float = 1.0
    optimizer_warmup_steps: int | None = None

    # Meters.
    diagnostics_freq: int = 500
    diagnostics_num_samples: int = 4
    diagnostics_num_steps: int = 10
    diagnostics_seed: int = 0

    # A world model has no actions to normalise; images stay in [0, 1] (the model maps them to
    # [-1, 1] itself), because ImageNet mean/std would break pixel-space diffusion targets.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )
    push_to_hub: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, value in preset_values(self.preset).items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        if self.adaworld_stage is None:
            self.adaworld_stage = 2 if self.lam_path else 1
        self._check_values()
        self._check_objective()

    @property
    def adversarial_pass(self) -> bool:
        """Whether training runs the adversarial z-only pass (only CLAW with `adversarial`)."""
        return self.objective == "claw" and self.adversarial

    @property
    def deterministic_world_model(self) -> bool:
        """True where the world model is a deterministic forward-dynamics model (LAPO, AdaWorld stage 1)."""
        return self.objective == "lapo" or (self.objective == "adaworld" and self.adaworld_stage == 1)

    def _check_objective(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ClawConfigError(f"--policy.objective={self.objective!r} is not one of {', '.join(OBJECTIVES)}")
        if self.lam_shift and self.objective != "claw":
            raise ClawConfigError(
                f"--policy.lam_shift={self.lam_shift} is an option of objective=claw only; drop it for "
                f"--policy.objective={self.objective}"
            )
        if self.objective == "lapo":
            if self.vq_groups < 1 or self.latent_dim % self.vq_groups:
                raise ClawConfigError(
                    f"--policy.vq_groups={self.vq_groups} must divide --policy.latent_dim={self.latent_dim}"
                )
            if self.vq_codebook_size < 2 or not 0.0 <= self.vq_decay < 1.0 or self.vq_commitment < 0:
                raise ClawConfigError(
                    "--policy.vq_codebook_size must be >= 2, --policy.vq_decay in [0, 1), --policy.vq_commitment >= 0"
                )
        if self.vae_beta < 0:
            raise ClawConfigError(f"--policy.vae_beta={self.vae_beta} must be >= 0")
        if self.adaworld_stage not in (1, 2):
            raise ClawConfigError(f"--policy.adaworld_stage={self.adaworld_stage} must be 1 or 2")
        if self.lam_path and not (self.objective == "adaworld" and self.adaworld_stage == 2):
            raise ClawConfigError(
                f"--policy.lam_path is the frozen LAM of AdaWorld's stage 2; it needs --policy.objective=adaworld "
                f"and --policy.adaworld_stage=2 (got objective={self.objective!r}, stage {self.adaworld_stage})"
            )

    def _check_values(self) -> None:
        """Fails at parse time, before any dataset is opened, on inconsistent numbers."""
        if self.image_size % self.patch_size != 0:
            raise ClawConfigError(
                f"--policy.image_size={self.image_size} is not divisible by --policy.patch_size={self.patch_size}; "
                f"pick an image size that is a multiple of the patch (e.g. {self.image_size // self.patch_size * self.patch_size or self.patch_size})"
            )
        if not 1 <= self.num_action_tokens <= self.max_action_tokens:
            raise ClawConfigError(
                f"--policy.num_action_tokens={self.num_action_tokens} must be between 1 and the world model's "
                f"maximum --policy.max_action_tokens={self.max_action_tokens} (the paper uses 4); "
                "lower num_action_tokens or raise max_action_tokens"
            )
        if self.frame_stride < 1:
            raise ClawConfigError(
                f"--policy.frame_stride={self.frame_stride} must be >= 1 (1 = consecutive frames)"
            )
        if self.wm_depth < 2 or self.wm_depth % 2:
            raise ClawConfigError(
                f"--policy.wm_depth={self.wm_depth} must be even and >= 2 (U-ViT in/out halves)"
            )
        for dim_name, heads_name in (("lam_dim", "lam_heads"), ("wm_dim", "wm_heads")):
            dim, heads = getattr(self, dim_name), getattr(self, heads_name)
            if dim % heads:
                raise ClawConfigError(
                    f"--policy.{dim_name}={dim} is not divisible by --policy.{heads_name}={heads}"
                )
        if self.init_scheme not in INIT_SCHEMES:
            raise ClawConfigError(
                f"--policy.init_scheme={self.init_scheme!r} is not one of {', '.join(INIT_SCHEMES)}"
            )
        for name, choices in (
            ("lam_tokens", LAM_TOKENS),
            ("lam_latent_norm", LATENT_NORMS),
            ("wm_action_conditioning", ACTION_CONDITIONING),
            ("diffusion_target", DIFFUSION_TARGETS),
            ("prediction", PREDICTIONS),
            ("loss_weighting", LOSS_WEIGHTINGS),
            ("sampler", SAMPLERS),
        ):
            if getattr(self, name) not in choices:
                raise ClawConfigError(f"--policy.{name}={getattr(self, name)!r} is not one of {', '.join(choices)}")
        if not self.residual_scale > 0:
            raise ClawConfigError(f"--policy.residual_scale={self.residual_scale} must be > 0")
        if self.lam_shift < 0 or self.lam_shift_start_step < 0:
            raise ClawConfigError(
                f"--policy.lam_shift={self.lam_shift} and --policy.lam_shift_start_step={self.lam_shift_start_step} "
                "must be >= 0"
            )
        if self.adversarial_start_step < 0:
            raise ClawConfigError(f"--policy.adversarial_start_step={self.adversarial_start_step} must be >= 0")
        if self.adversarial_steps < 1 or self.num_sampling_steps < 1:
            raise ClawConfigError("--policy.adversarial_steps and --policy.num_sampling_steps must be >= 1")

    # LeRobot hooks.

    @property
    def clip_span(self) -> int:
        """Frames between o_i and o_{i+c}: c · frame_stride."""
        return self.num_action_tokens * self.frame_stride

    @property
    def observation_delta_indices(self) -> list[int]:
        # o_i, o_{i+s}, ..., o_{i+c·s}: the conditioning frame and the c targets.
        return list(range(0, self.clip_span + 1, self.frame_stride))

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    @property
    def drop_n_last_frames(self) -> int:
        # Read by LeRobot's EpisodeAwareSampler: no sample starts where its clip would cross the end.
        return self.clip_span

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=tuple(self.optimizer_betas),
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> ConstantWithWarmupSchedulerConfig:
        return ConstantWithWarmupSchedulerConfig(num_warmup_steps=self.optimizer_warmup_steps)

    def validate_features(self) -> None:
        """Needs one camera; resolves `image_key` to it so the checkpoint records which one."""
        cameras = list(self.image_features)
        if not cameras:
            found = sorted(self.input_features or {})
            raise ValueError(
                "The claw policy needs at least one camera (an image or video feature such as "
                f"observation.images.front) but the dataset has none; its features are {found}. "
                "Train on a dataset with a camera, e.g. one written by claw-convert-videos."
            )
        if self.image_key is None:
            self.image_key = cameras[0]
            if len(cameras) > 1:
                logging.info(
                    "claw: training on camera %s (of %s); set --policy.image_key to choose",
                    self.image_key,
                    cameras,
                )
        elif self.image_key not in cameras:
            raise ValueError(
                f"--policy.image_key={self.image_key} is not a camera of the dataset; cameras: {cameras}. "
                "Pass one of them (or leave image_key unset to take the first)."
            )

    def validate_episode_lengths(self, lengths: Sequence[int], source: str = "the dataset") -> None:
        """Fails before training when no episode is long enough for one clip o_i..o_{i+c·s}.

        Episodes shorter than the clip are skipped by LeRobot's sampler (with a warning here); if
        that leaves nothing to train on, the message names the longest episode and the fix.
        """
        lengths = [int(n) for n in lengths]
        need = self.clip_span + 1
        short = [i for i, n in enumerate(lengths) if n < need]
        if not lengths or len(short) == len(lengths):
            longest = max(lengths, default=0)
            fixes = []
            if (longest - 1) // self.num_action_tokens >= 1:
                fixes.append(
                    f"lower --policy.frame_stride to at most {(longest - 1) // self.num_action_tokens}"
                )
            if (longest - 1) // self.frame_stride >= 1:
                fixes.append(
                    f"lower --policy.num_action_tokens to at most {(longest - 1) // self.frame_stride}"
                )
            fixes.append("use longer episodes")
            raise ValueError(
                f"Every episode of {source} is shorter than one claw clip: num_action_tokens={self.num_action_tokens} x "
                f"frame_stride={self.frame_stride} needs {need} frames per episode, but the longest episode has "
                f"{longest} frames. Fix: {', or '.join(fixes)}."
            )
        if short:
            logging.warning(
                "claw: %d of %d episodes are shorter than %d frames (num_action_tokens x frame_stride + 1) and are "
                "never sampled: %s",
                len(short),
                len(lengths),
                need,
                short[:20],
            )
