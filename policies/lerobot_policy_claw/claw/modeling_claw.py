"""The `claw` LeRobot policy: a thin wrapper over the pure-torch `lerobot_claw.CLAW`.

CLAW (continuous latent action world models, adversarial latent regularisation) learns a latent
action model and a diffusion world model from action-free video. As a LeRobot policy it trains with
`lerobot-train` on any dataset with a camera; it has no actions to select (that is `claw_act`, which
is pretrained on the latents this model infers). The wrapper owns what LeRobot needs and the model
does not: batch keys, [0, 1] ↔ [-1, 1], padded-frame masking, the step counter behind the
adversarial δ schedule, and the meters of `diagnostics.py`.
"""


import contextvars
import json
from pathlib import Path
from typing import Any

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from safetensors.torch import load_file
from torch import Tensor

from lerobot_claw import CLAW, VPSDE, LatentActionModel, UViT, adversarial_weight
from lerobot_claw.fdm import DeterministicFDM
from lerobot_claw.vae_lam import VariationalLAM
from lerobot_claw.vq import QuantizedLAM, VectorQuantizer
from lerobot_policy_claw.claw.configuration_claw import ClawConfig
from lerobot_policy_claw.claw.diagnostics import compute_meters, latent_spread
from lerobot_policy_claw.claw.processor_claw import resize_frames


def build_model(config: ClawConfig) -> CLAW:
    """Maps the config onto the `lerobot_claw` constructors, in one place.

    objective `claw`: LatentActionModel + CLAW; `lapo`: QuantizedLAM + DeterministicFDM; `adaworld`:
    VariationalLAM + DeterministicFDM (stage 1) or + CLAW (stage 2, the diffusion world model)."""
    common = {
        "image_size": config.image_size,
        "patch_size": config.patch_size,
        "latent_dim": config.latent_dim,
        "init": config.init_scheme,
    }
    lam_kwargs = dict(
        dim=config.lam_dim,
        depth=config.lam_depth,
        heads=config.lam_heads,
        mlp_ratio=config.mlp_ratio,
        tokens=config.lam_tokens,
        latent_norm=config.lam_latent_norm,
        spatial_position=config.lam_spatial_position,
        **common,
    )
    if config.objective == "claw":
        lam = LatentActionModel(**lam_kwargs)
    elif config.objective == "lapo":
        quantizer = VectorQuantizer(
            config.latent_dim, config.vq_groups, config.vq_codebook_size, config.vq_commitment, config.vq_decay
        )
        lam = QuantizedLAM(LatentActionModel(**lam_kwargs), quantizer)
    else:  # adaworld: the head gives mean and log-variance
        lam = VariationalLAM(
            LatentActionModel(**{**lam_kwargs, "latent_dim": 2 * config.latent_dim}), beta=config.vae_beta
        )
    world_model = UViT(
        dim=config.wm_dim,
        depth=config.wm_depth,
        heads=config.wm_heads,
        mlp_ratio=config.mlp_ratio,
        max_actions=config.max_action_tokens,
        action_conditioning=config.wm_action_conditioning,
        **common,
    )
    sde = VPSDE(beta_0=config.beta_0, beta_1=config.beta_1)
    model_class = DeterministicFDM if config.deterministic_world_model else CLAW
    return model_class(
        lam,
        world_model,
        sde,
        target=config.diffusion_target,
        residual_scale=config.residual_scale,
        loss_weighting=config.loss_weighting,
        min_snr_gamma=config.min_snr_gamma,
        prediction=config.prediction,
        sampler=config.sampler,
    )


def load_frozen_lam(model: CLAW, lam_path: str) -> None:
    """AdaWorld stage 2: the LAM weights of a stage-1 checkpoint (`model.lam.*` of its
    model.safetensors; weights only, no pickle), loaded strictly and frozen."""
    from lerobot_policy_claw.claw.configuration_claw import ClawConfigError

    folder = Path(lam_path)
    weights, config_file = folder / "model.safetensors", folder / "config.json"
    if not weights.is_file() or not config_file.is_file():
        raise ClawConfigError(
            f"--policy.lam_path={lam_path}: no config.json + model.safetensors there; pass the AdaWorld stage-1 "
            "run's checkpoints/last/pretrained_model folder"
        )
    saved = json.loads(config_file.read_text())
    if saved.get("type") != "claw" or saved.get("objective") != "adaworld" or saved.get("adaworld_stage") != 1:
        raise ClawConfigError(
            f"--policy.lam_path={lam_path} is not an AdaWorld stage-1 checkpoint (type {saved.get('type')!r}, "
            f"objective {saved.get('objective')!r}, stage {saved.get('adaworld_stage')!r}); train one with "
            "--policy.objective=adaworld --policy.adaworld_stage=1"
        )
    prefix = "model.lam."
    state = {k[len(prefix) :]: v for k, v in load_file(str(weights)).items() if k.startswith(prefix)}
    try:
        model.lam.load_state_dict(state, strict=True)
    except RuntimeError as err:
        raise ClawConfigError(
            f"--policy.lam_path={lam_path}: its LAM does not fit this config (same preset and lam_* flags as "
            f"stage 1 needed): {err}"
        ) from err


# Set while `from_pretrained` builds the policy: its weights (a frozen LAM included) then come from
# the checkpoint, so AdaWorld's `lam_path` is not read again (it may not exist on this machine).
_LOADING_CHECKPOINT = contextvars.ContextVar("claw_loading_checkpoint", default=False)


class ClawPolicy(PreTrainedPolicy):
    """LeRobot policy type `claw`: trains the CLAW latent action world model; selects no actions."""

    config_class = ClawConfig
    name = "claw"

    def __init__(
        self,
        config: ClawConfig,
        dataset_stats: dict[str, dict[str, Tensor]] | None = None,
        dataset_meta: Any | None = None,
        **kwargs: Any,
    ):
        """
        Args:
            config: The policy config (features filled by `make_policy` from the dataset).
            dataset_stats: Unused: images are not normalised and there are no actions.
            dataset_meta: `LeRobotDatasetMetadata` given by `make_policy`; its episode lengths are
                checked against the clip length before training starts.
        """
        super().__init__(config)
        config.validate_features()
        if dataset_meta is not None:
            config.validate_episode_lengths(
                list(dataset_meta.episodes["length"]),
                source=f"dataset {getattr(dataset_meta, 'repo_id', '')}".strip(),
            )
        self.model = build_model(config)
        self.lam_frozen = config.objective == "adaworld" and config.adaworld_stage == 2
        if self.lam_frozen:
            if not _LOADING_CHECKPOINT.get():
                if not config.lam_path:
                    from lerobot_policy_claw.claw.configuration_claw import ClawConfigError

                    raise ClawConfigError(
                        "--policy.adaworld_stage=2 trains the world model on a frozen stage-1 LAM: pass "
                        "--policy.lam_path=<stage-1 run>/checkpoints/last/pretrained_model"
                    )
                load_frozen_lam(self.model, config.lam_path)
            self.model.lam.requires_grad_(False)
            self.model.lam.frozen = True  # posterior means, whatever mode a caller sets
            self.model.lam.eval()
        # Optimizer steps taken, saved with the weights so a resumed run continues the δ schedule.
        self.register_buffer("train_step", torch.zeros((), dtype=torch.long))
        self._meters: dict[str, float] = {}
        self._last_latents: Tensor | None = None
        # The loss computes z internally; a hook reads it for the collapse meters at no extra cost.
        self.model.lam.register_forward_hook(self._keep_latents)

    def _keep_latents(self, module: torch.nn.Module, args: Any, output: Tensor) -> None:
        self._last_latents = output.detach()

    @property
    def image_key(self) -> str:
        """The camera the model was trained on."""
        return self.config.image_key

    @classmethod
    def from_pretrained(cls, *args: Any, **kwargs: Any):
        token = _LOADING_CHECKPOINT.set(True)
        try:
            return super().from_pretrained(*args, **kwargs)
        finally:
            _LOADING_CHECKPOINT.reset(token)

    def train(self, mode: bool = True):
        """A frozen LAM stays in eval mode (posterior means, no BatchNorm statistics updates)."""
        super().train(mode)
        if getattr(self, "lam_frozen", False):
            self.model.lam.eval()
        return self

    @property
    def unit_norm_latents(self) -> bool:
        """True where the latents are unit-norm by construction (CLAW); the baselines' are not."""
        return self.config.objective == "claw"

    def get_optim_params(self) -> Any:
        if self.lam_frozen:
            return [p for p in self.parameters() if p.requires_grad]
        return self.parameters()

    def reset(self) -> None:
        """No per-episode state: the model is called on whole clips."""

    def update(self) -> None:
        """Called by lerobot-train after every optimizer step: advances the δ schedule."""
        self.train_step += 1

    @property
    def adversarial_delta(self) -> float:
        """δ for the current step (0 with the adversarial pass off)."""
        if not self.config.adversarial_pass:
            return 0.0
        cfg = self.config
        return adversarial_weight(
            int(self.train_step) - cfg.adversarial_start_step,
            cfg.adversarial_steps,
            cfg.adversarial_gamma,
            cfg.adversarial_cap,
        )

    def _to_model(self, images: Tensor) -> Tensor:
        """[0, 1] at any resolution → [-1, 1] at the model resolution."""
        return resize_frames(images, self.config.image_size) * 2.0 - 1.0

    def _clip_from_batch(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """The camera clip `(B, c+1, 3, H, W)` and a `(B,)` mask of samples without padded frames."""
        key = self.config.image_key
        if key not in batch:
            raise KeyError(f"claw expects the camera {key!r} in the batch; got keys {sorted(batch)}")
        frames = batch[key]
        expected = self.config.num_action_tokens + 1
        if frames.dim() != 5 or frames.shape[1] != expected:
            raise ValueError(
                f"claw needs clips of {expected} frames (B, {expected}, 3, H, W) under {key}, got {tuple(frames.shape)}; "
                "build the dataset with the policy's observation_delta_indices (lerobot-train does this)"
            )
        pad = batch.get(f"{key}_is_pad")
        valid = torch.ones(frames.shape[0], dtype=torch.bool, device=frames.device)
        if pad is not None:
            valid = ~pad.to(frames.device).bool().reshape(frames.shape[0], -1).any(dim=1)
        return frames, valid

    @property
    def lam_shift(self) -> int:
        """The LAM's random view shift at the current step (`lam_shift` from `lam_shift_start_step`)."""
        cfg = self.config
        return cfg.lam_shift if int(self.train_step) >= cfg.lam_shift_start_step else 0

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Joint LAM + world model loss on the batch's clips; logs losses, δ and the meters."""
        frames, valid = self._clip_from_batch(batch)
        delta = self.adversarial_delta
        logs: dict[str, float] = {"delta": delta, "valid_fraction": float(valid.float().mean())}
        if not bool(valid.any()):
            # Only reachable without LeRobot's sampler (e.g. an eval split): keep the graph and the
            # log keys, contribute nothing.
            loss = sum(p.reshape(-1)[0] for p in self.parameters()) * 0.0
            logs.update(
                {"loss_cond": 0.0, "loss_zonly": 0.0}, **latent_spread(torch.ones(1, self.config.latent_dim))
            )
            logs.update(self._meters)
            return loss, logs
        clip = self._to_model(frames[valid])  # (B', c+1, 3, H, W) in [-1, 1]
        shift = {"lam_shift": self.lam_shift} if self.lam_shift else {}  # CLAW's option; off by default
        out = self.model.training_loss(clip, delta, adversarial=self.config.adversarial_pass, **shift)
        logs["loss_cond"] = float(out["loss_cond"].detach())
        if not self.config.deterministic_world_model:  # a deterministic FDM has no z-only pass
            logs["loss_zonly"] = float(out["loss_zonly"].detach())
        for name in ("loss_latent", "perplexity", "kl"):  # the baselines' bottleneck terms
            if name in out:
                logs[name] = float(out[name].detach())
        if self._last_latents is not None:
            logs.update(latent_spread(self._last_latents))
        if self.training and self._diagnostics_due():
            n = self.config.diagnostics_num_samples
            meters = compute_meters(
                self.model, clip[:n].detach(), self.config.diagnostics_num_steps, self.config.diagnostics_seed
            )
            # Latent spread over a few samples says little; the per-step batch values cover it.
            self._meters = {k: v for k, v in meters.items() if not k.startswith("latent_")}
            if self.config.deterministic_world_model:  # no z-only pass: its meters are NaN, not logged
                self._meters = {k: v for k, v in self._meters.items() if "zonly" not in k and "leakage" not in k}
        # The last measurement is logged on every step so every rank emits the same keys each step
        # and LeRobot's windowed averages show the latest figures rather than zeros.
        logs.update(self._meters)
        return out["loss"], logs

    def _diagnostics_due(self) -> bool:
        freq = self.config.diagnostics_freq
        return freq > 0 and (int(self.train_step) % freq == 0 or not self._meters)

    @torch.no_grad()
    def encode_latent_actions(self, frames: Tensor) -> Tensor:
        """Latent actions of consecutive frames.

        Args:
            frames: `(B, T, 3, H, W)` float in [0, 1] at any resolution; pairs are consecutive
                entries (pick them `frame_stride` apart in the source video).

        Returns:
            `(B, T-1, latent_dim)` unit-norm latents.
        """
        if frames.dim() != 5 or frames.shape[1] < 2:
            raise ValueError(
                f"encode_latent_actions takes frames (B, T>=2, 3, H, W), got {tuple(frames.shape)}"
            )
        return self.model.encode(self._to_model(frames.to(self.train_step.device)))

    @torch.no_grad()
    def rollout(
        self,
        first_frame: Tensor,
        latents: Tensor,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
        sampler: str | None = None,
    ) -> Tensor:
        """Imagines frames from a first frame and a latent sequence (autoregressive beyond c steps).

        Args:
            first_frame: `(B, 3, H, W)` float in [0, 1] at any resolution.
            latents: `(B, L, latent_dim)`; any L (chunks of `max_action_tokens`).
            num_steps: ODE steps per chunk; None means `config.num_sampling_steps`.
            generator: Source of the initial noise, for reproducible rollouts.
            sampler: ODE solver; None means `config.sampler`.

        Returns:
            `(B, L, 3, image_size, image_size)` float in [0, 1].
        """
        if first_frame.dim() != 4 or latents.dim() != 3:
            raise ValueError(
                f"rollout takes first_frame (B, 3, H, W) and latents (B, L, latent_dim), "
                f"got {tuple(first_frame.shape)} and {tuple(latents.shape)}"
            )
        device = self.train_step.device
        first = self._to_model(first_frame.to(device))
        steps = self.config.num_sampling_steps if num_steps is None else num_steps
        frames = self.model.rollout(
            first, latents.to(device=device, dtype=first.dtype), steps, generator, sampler=sampler
        )
        return ((frames + 1.0) / 2.0).clamp(0.0, 1.0)

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        raise NotImplementedError(self._no_actions_message())

    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        raise NotImplementedError(self._no_actions_message())

    @staticmethod
    def _no_actions_message() -> str:
        return (
            "The claw policy is a latent action world model trained on action-free video: it infers latent "
            "actions (encode_latent_actions) and imagines frames (rollout) but has no robot actions to select. "
            "To act, relabel a dataset with claw-relabel and train the claw_act policy "
            "(lerobot-train --policy.type=claw_act), or plan with lerobot_claw.mpc_cem over ClawPolicy.rollout."
        )
