"""claw-diagnose: prediction, controllability, leakage and collapse meters of a CLAW checkpoint.

Examples:

    # A lerobot-train checkpoint on a local dataset, figures printed and written as JSON
    claw-diagnose --policy.path=outputs/train/claw/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/block_world --dataset.root=data/block_world --output=meters.json

    # A Hub model id from the local HF cache (HF_HUB_OFFLINE=1), fewer samples and ODE steps
    HF_HUB_OFFLINE=1 claw-diagnose --policy.path=org/claw_block_world --policy.device=cpu \\
        --dataset.repo_id=local/block_world --dataset.root=data/block_world --num_samples=8 --num_steps=10

    # Adv vs No-Adv leakage that does not ask the adversary's own decoder: 3 fresh z-only decoders
    claw-diagnose --policy.path=outputs/train/claw/checkpoints/last/pretrained_model \\
        --dataset.repo_id=local/play --dataset.root=data/play --zonly_decoder_steps=2000 --output=leak.json

The JSON holds every key of `diagnostics.SAMPLING_METERS` and `diagnostics.LATENT_METERS` plus the
run description (`checkpoint`, `dataset`, `image_key`, `num_samples`, `num_steps`, `train_step`,
`adversarial_delta`, `sampler`: `--policy.sampler=dpmpp_2m` picks the ODE solver). On a dataset
with an `action` column it also holds the action probe (`action_probe`, `pixel_anchor`, and
`leakage_probe` when there is an `observation.state`; see `action_probe.py`; each with a `cv`
block, `--probe_folds`-fold cross-validation over episodes), otherwise `action_probe_note` says why not. `--zonly_decoder_steps=N` adds the fresh z-only decoder leakage
meter (`zonly_decoder`, see `zonly_probe.py`; any dataset, minutes of CPU per decoder seed at the
demo's size). docs/reference/claw-diagnose.md explains each figure.
"""

# No `from __future__ import annotations`: parser.wrap() reads the real annotation of the config argument.

import json
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs import parser
from lerobot.configs.default import DatasetConfig
from lerobot.configs.policies import PreTrainedConfig
from tqdm import tqdm

from lerobot_policy_claw.claw.diagnostics import (
    LATENT_METERS,
    SAMPLING_METERS,
    meter_summary,
    per_sample_psnrs,
)
from lerobot_policy_claw.diagnose.action_probe import (
    ACTION,
    PROBE_FOLDS,
    action_probe,
    format_probe,
    read_probe_pairs,
)
from lerobot_policy_claw.diagnose.zonly_probe import format_zonly, zonly_decoder_probe


@dataclass
class DiagnoseConfig:
    # The dataset to measure on: --dataset.repo_id, --dataset.root, --dataset.episodes, --dataset.video_backend.
    dataset: DatasetConfig
    # --policy.path=<checkpoint folder | Hub repo id>; --policy.device=cpu etc. override its config.
    policy: PreTrainedConfig | None = None
    # Write the figures as JSON here (the folder is created).
    output: Path | None = None
    # Clips measured, spread evenly over every valid start frame of the dataset.
    num_samples: int = 16
    # Probability-flow ODE steps per prediction; None uses the checkpoint's num_sampling_steps.
    num_steps: int | None = None
    # Clips per model call.
    batch_size: int = 8
    # Seed of the initial noise and random latents (same seed, same figures).
    seed: int = 0
    # Action probe (datasets with an `action` column) and z-only decoder: at most this many
    # (o_i, o_{i+stride}) pairs, evenly subsampled over the dataset.
    max_probe_pairs: int = 4000
    # The action / leakage probes also under k-fold cross-validation over whole episodes (each block
    # of episodes held out in turn): each probe's `cv` gives the per-fold figures, their mean and
    # spread beside the standard last-quarter split. 0 = off; at most one fold per episode.
    probe_folds: int = PROBE_FOLDS
    # Fresh z-only decoder leakage meter (0 = off, the default): train this many steps of a *new*
    # world model of the checkpoint's architecture on the z-only task (x_{i+s} from the frozen LAM's
    # z, no o_i) on the first three quarters of the episodes, score true z against shuffled z on the
    # last quarter. Unlike `leakage_psnr` it does not ask the adversary's own opponent, so it compares
    # an adversarial run with a No-Adv one. Uses up to --max_probe_pairs pairs; no `action` needed.
    zonly_decoder_steps: int = 0
    # Fresh decoders (init and batch seeds --seed, --seed+1, ...): the JSON gives their mean and spread.
    zonly_decoder_seeds: int = 3
    # Pairs per decoder step.
    zonly_decoder_batch_size: int = 48

    def __post_init__(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            cli_overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=cli_overrides)
            self.policy.pretrained_path = Path(policy_path) if Path(policy_path).exists() else policy_path
        if self.num_samples < 1 or self.batch_size < 1:
            raise ValueError("--num_samples and --batch_size must be >= 1")
        if self.max_probe_pairs < 4:
            raise ValueError(f"--max_probe_pairs={self.max_probe_pairs} must be >= 4 (train and test pairs of the action probe)")
        if self.probe_folds < 0 or self.probe_folds == 1:
            raise ValueError(f"--probe_folds={self.probe_folds}: use 0 (no cross-validation) or >= 2 folds")
        if self.zonly_decoder_steps < 0 or self.zonly_decoder_seeds < 1 or self.zonly_decoder_batch_size < 1:
            raise ValueError(
                f"--zonly_decoder_steps={self.zonly_decoder_steps} must be >= 0 (0 = off), --zonly_decoder_seeds="
                f"{self.zonly_decoder_seeds} and --zonly_decoder_batch_size={self.zonly_decoder_batch_size} >= 1"
            )
        if self.num_steps is not None and self.num_steps < 1:
            raise ValueError("--num_steps must be >= 1 (or unset for the checkpoint's num_sampling_steps)")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


def _load_policy(cfg: DiagnoseConfig) -> tuple[Any, Any]:
    """The ClawPolicy and its checkpoint pre-processor (fresh claw processors if it has none)."""
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.processor.pipeline import ProcessorMigrationError

    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy
    from lerobot_policy_claw.claw.processor_claw import make_claw_pre_post_processors

    if cfg.policy is None:
        raise ValueError("claw-diagnose needs --policy.path=<checkpoint folder or Hub repo id>")
    if cfg.policy.type != "claw":
        raise ValueError(
            f"--policy.path={cfg.policy.pretrained_path} is a {cfg.policy.type!r} checkpoint; claw-diagnose needs a claw one"
        )
    path = str(cfg.policy.pretrained_path)
    policy = ClawPolicy.from_pretrained(path, config=cfg.policy)
    try:
        preprocessor, _ = make_pre_post_processors(
            policy.config,
            pretrained_path=path,
            preprocessor_overrides={"device_processor": {"device": policy.config.device}},
        )
    # A bare save_pretrained folder has no processor files (LeRobot 0.6.1 then suggests a migration).
    except (FileNotFoundError, OSError, ProcessorMigrationError) as err:
        logging.info("claw-diagnose: no processors in %s (%s); using fresh claw processors", path, err)
        preprocessor, _ = make_claw_pre_post_processors(policy.config)
    return policy, preprocessor


def _dataset(cfg: DiagnoseConfig, policy: Any) -> tuple[Any, list[int]]:
    """The dataset with the policy's clip delta indices, and the evenly spaced start frames."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.sampler import EpisodeAwareSampler

    meta = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision)
    key = policy.image_key
    if key not in meta.camera_keys:
        raise ValueError(
            f"the checkpoint was trained on camera {key!r} but dataset {cfg.dataset.repo_id} has cameras {meta.camera_keys}; "
            "measure on a dataset with that camera"
        )
    policy.config.validate_episode_lengths(
        list(meta.episodes["length"]), source=f"dataset {cfg.dataset.repo_id}"
    )
    dataset = LeRobotDataset(
        cfg.dataset.repo_id,
        root=cfg.dataset.root,
        episodes=cfg.dataset.episodes,
        delta_timestamps=resolve_delta_timestamps(policy.config, meta),
        revision=cfg.dataset.revision,
        video_backend=cfg.dataset.video_backend,
    )
    sampler = EpisodeAwareSampler(
        meta.episodes["dataset_from_index"],
        meta.episodes["dataset_to_index"],
        episode_indices_to_use=dataset.episodes,
        drop_n_last_frames=policy.config.drop_n_last_frames,
        absolute_to_relative_idx=dataset.absolute_to_relative_idx,
    )
    starts = sampler.indices
    picks = np.unique(
        np.linspace(0, len(starts) - 1, num=min(cfg.num_samples, len(starts))).round().astype(int)
    )
    return dataset, [starts[i] for i in picks]


@torch.no_grad()
def diagnose(cfg: DiagnoseConfig) -> dict[str, Any]:
    """Measures every meter of `diagnostics.py` on `cfg.num_samples` clips of the dataset."""
    policy, preprocessor = _load_policy(cfg)
    dataset, starts = _dataset(cfg, policy)
    key = policy.image_key
    num_steps = cfg.num_steps or policy.config.num_sampling_steps
    collected: dict[str, list[torch.Tensor]] = {}
    batches = [starts[i : i + cfg.batch_size] for i in range(0, len(starts), cfg.batch_size)]
    for b, indices in enumerate(tqdm(batches, desc="claw-diagnose", unit="batch")):
        items = [dataset[i] for i in indices]
        frames = torch.stack([item[key] for item in items])
        if not frames.is_floating_point():
            frames = frames.float() / 255.0
        batch = preprocessor({key: frames})
        clip = policy._to_model(batch[key])  # (B, c+1, 3, H, W) in [-1, 1]
        for name, value in per_sample_psnrs(policy.model, clip, num_steps, seed=cfg.seed + b).items():
            collected.setdefault(name, []).append(value.detach().cpu())
    meters = meter_summary({name: torch.cat(values) for name, values in collected.items()})
    backend = cfg.dataset.video_backend
    pairs = None  # both meters on: decode and encode the pairs once for the two
    if cfg.zonly_decoder_steps > 0 and ACTION in dataset.meta.features:
        pairs = read_probe_pairs(policy, preprocessor, dataset, cfg.max_probe_pairs, backend, diffs=True, next_frames=True)
    probe = action_probe(policy, preprocessor, dataset, cfg.max_probe_pairs, backend, pairs=pairs, folds=cfg.probe_folds)
    if cfg.zonly_decoder_steps > 0:
        probe |= zonly_decoder_probe(
            policy, preprocessor, dataset, cfg.zonly_decoder_steps, cfg.zonly_decoder_seeds,
            cfg.zonly_decoder_batch_size, cfg.max_probe_pairs, num_steps, cfg.seed, backend, pairs=pairs,
        )  # fmt: skip
    return {
        **meters,
        **probe,
        "checkpoint": str(cfg.policy.pretrained_path),
        "dataset": cfg.dataset.repo_id,
        "image_key": key,
        "num_samples": len(starts),
        "num_steps": num_steps,
        "sampler": policy.config.sampler,
        "train_step": int(policy.train_step),
        "adversarial_delta": policy.adversarial_delta,
    }


def format_report(result: dict[str, Any]) -> str:
    """The figures as aligned `name  value` lines, meters first."""
    lines = [
        f"claw-diagnose  {result['checkpoint']}  on  {result['dataset']}  ({result['num_samples']} clips, {result['num_steps']} {result.get('sampler', 'euler')} ODE steps)"
    ]
    for name in (*SAMPLING_METERS, *LATENT_METERS):
        unit = " dB" if "psnr" in name else ""
        lines.append(f"  {name:<24}{result[name]:>10.3f}{unit}")
    lines.append(f"  {'train_step':<24}{result['train_step']:>10d}")
    lines.append(f"  {'adversarial_delta':<24}{result['adversarial_delta']:>10.3f}")
    lines += format_probe(result)
    lines += format_zonly(result)
    return "\n".join(lines)


@parser.wrap()
def diagnose_cli(cfg: DiagnoseConfig) -> dict[str, Any]:
    result = diagnose(cfg)
    print(format_report(result))  # noqa: T201
    if cfg.output is not None:
        cfg.output.parent.mkdir(parents=True, exist_ok=True)
        cfg.output.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {cfg.output}")  # noqa: T201
    return result


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    from draccus.utils import ParsingError

    try:
        diagnose_cli()
    except (ValueError, ParsingError) as err:  # bad flags, checkpoint or dataset: the message says what to change
        # draccus wraps a ValueError of DiagnoseConfig.__post_init__ (a bad flag value) in a ParsingError.
        cause = err.__cause__ if isinstance(err, ParsingError) and isinstance(err.__cause__, ValueError) else err
        print(f"claw-diagnose: error: {cause}", file=sys.stderr)  # noqa: T201
        sys.exit(2)


if __name__ == "__main__":
    main()
