"""The action probe of `claw-diagnose`: how much of the real action (and of the next state) the latents carry.

For a dataset with an `action` column, every pair (o_i, o_{i+s}) inside an episode (s = the
checkpoint's `frame_stride`; a pair never crosses an episode end) is encoded with the checkpoint's
own pre-processor and `ClawPolicy.encode_latent_actions`. The probe target of a pair is the mean
action over its window [i, i+s) (the action at frame t moves frame t to t+1). The first three
quarters of the episodes fit, the last quarter scores (`lerobot_claw.episode_split`).

Results (docs/reference/claw-diagnose.md, "Action probe"):
- `action_probe`: held-out ridge R² of the target from z per action dimension, `mean_r2_xyz` over the
  first three dimensions (dx, dy, dz), and the nearest-neighbour retrieval error of the paper's
  closest-action lookup (test latents looked up among the train latents) beside its chance baseline.
- `pixel_anchor`: the same ridge probe on PCA (latent_dim components, fitted on the train
  episodes) of the raw frame difference o_{i+s} - o_i at the model resolution.
- `leakage_probe` (if the dataset has `observation.state`): ridge R² of z against the *next
  absolute* state s_{i+s} (what a leaking latent encodes), and the pixel anchor on the same target.
- `cv` in each of the three (with `folds` >= 2): the same probes under k-fold cross-validation over
  whole episodes (`lerobot_claw.episode_folds`; the PCA refitted in each fold), fitted and scored by
  `lerobot_claw.cross_validated_ridge` (`out_of_fold_r2`): the pooled out-of-fold R² per dimension and its headline, the
  headline per fold and the folds' standard deviation. The standard split scores a quarter of the
  episodes, so its figure moves with which episodes those are; the folds score every episode once
  and say by how much (docs/reference/claw-diagnose.md, "Action probe").
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from lerobot_claw import (
    chance_action_error,
    cross_validated_ridge,
    episode_folds,
    episode_split,
    nearest_neighbour_action_error,
    pca_apply,
    pca_fit,
    pixel_difference_features,
    ridge_probe,
)

ACTION = "action"
STATE = "observation.state"
PROBE_KEYS = ("action_probe", "pixel_anchor", "leakage_probe")
ENCODE_BATCH = 64  # pairs per encoder call
PROBE_FOLDS = 4  # claw-diagnose --probe_folds default: each quarter of the episodes held out in turn


def feature_names(feature: dict, prefix: str) -> list[str]:
    """Per-dimension names of a 1-D dataset feature (`names` list or `{"motors": [...]}`), else prefix_i."""
    dim = int(np.prod(feature["shape"]))
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    if isinstance(names, list | tuple) and len(names) == dim and all(isinstance(n, str) for n in names):
        return list(names)
    return [f"{prefix}_{i}" for i in range(dim)]


def pair_starts(episode_index: np.ndarray, frame_index: np.ndarray, stride: int, max_pairs: int) -> np.ndarray:
    """Row positions i of every pair (i, i+stride) within one episode, evenly subsampled to `max_pairs`.

    `episode_index` / `frame_index` are the per-row columns in row order (rows of an episode are
    consecutive, frame_index 0..L-1, as LeRobot stores them).
    """
    rows = np.arange(len(episode_index))
    ahead = rows + stride
    valid = ahead < len(episode_index)
    valid[valid] = (episode_index[ahead[valid]] == episode_index[rows[valid]]) & (
        frame_index[ahead[valid]] == frame_index[rows[valid]] + stride
    )
    starts = rows[valid]
    if len(starts) > max_pairs:
        starts = starts[np.unique(np.linspace(0, len(starts) - 1, num=max_pairs).round().astype(int))]
    return starts


def probe_columns(dataset: Any, wanted: list[str]) -> dict[str, np.ndarray]:
    """The per-row columns `wanted` of a LeRobotDataset as numpy arrays, in row order (no frame decoding)."""
    columns = dataset.hf_dataset.select_columns(wanted).with_format("numpy")[:]
    return {k: np.asarray(v) for k, v in columns.items()}


def pair_targets(actions: Tensor, starts: np.ndarray, stride: int) -> Tensor:
    """Mean action over each pair's window [i, i+stride) `(N, A)`; rows i .. i+stride-1 lie in i's episode."""
    return torch.stack([actions[torch.as_tensor(starts + k)] for k in range(stride)]).mean(dim=0)


def _per_dim(values: Tensor, names: list[str]) -> dict[str, float | None]:
    return {n: (None if math.isnan(v) else float(v)) for n, v in zip(names, values.tolist(), strict=True)}


def _mean(values: Tensor) -> float | None:
    finite = values[~torch.isnan(values)]
    # float64: a float32 mean of R² values near -60 is only good to ~4e-6.
    return float(finite.double().mean()) if finite.numel() else None


class _FrameReader:
    """Frames of chosen rows of one camera, decoded once per episode, as float `(N, 3, H, W)` in [0, 1]."""

    def __init__(self, dataset: Any, key: str, video_backend: str | None):
        self.dataset, self.key, self.backend = dataset, key, video_backend
        self.meta = dataset.meta

    def episode(self, episode: int, positions: np.ndarray, timestamps: np.ndarray) -> Tensor:
        """Frames at dataset positions `positions` of `episode`, whose frame timestamps are `timestamps`."""
        if self.key in self.meta.video_keys:
            from lerobot.datasets.video_utils import decode_video_frames

            info = self.meta.episodes[int(episode)]
            path = Path(self.meta.root) / self.meta.get_video_file_path(int(episode), self.key)
            offset = float(info[f"videos/{self.key}/from_timestamp"])
            ts = [offset + float(t) for t in timestamps]
            frames = decode_video_frames(path, ts, self.dataset.tolerance_s, self.backend)
            return frames.reshape(len(ts), *frames.shape[-3:]).float()
        # Image datasets: the item's clip starts at the row's own frame.
        frames = [self.dataset[int(p)][self.key] for p in positions]
        frames = torch.stack([f[0] if f.dim() == 4 else f for f in frames])
        return frames.float() / 255.0 if not frames.is_floating_point() else frames


def probe_pair_chunks(
    policy: Any, preprocessor: Any, dataset: Any, starts: np.ndarray, columns: dict[str, np.ndarray], stride: int,
    video_backend: str | None,
) -> Iterator[Tensor]:
    """The pairs (o_i, o_{i+stride}) at rows `starts`, in row order, as pre-processed chunks `(B, 2, 3, S, S)`
    in [0, 1] at the model resolution, on the policy's device; each episode's frames are decoded once."""
    key = policy.image_key
    reader = _FrameReader(dataset, key, video_backend)
    episodes = columns["episode_index"]
    for episode in dict.fromkeys(episodes[starts].tolist()):  # episodes in row order
        mine = starts[episodes[starts] == episode]
        needed = np.unique(np.concatenate([mine, mine + stride]))
        frames = reader.episode(episode, needed, columns["timestamp"][needed])
        where = {int(r): j for j, r in enumerate(needed)}
        for b in range(0, len(mine), ENCODE_BATCH):
            chunk = mine[b : b + ENCODE_BATCH]
            pair = torch.stack(
                [frames[[where[int(r)] for r in chunk]], frames[[where[int(r) + stride] for r in chunk]]], dim=1
            )  # (B, 2, 3, H, W) in [0, 1]
            yield preprocessor({key: pair})[key]  # resized to the model resolution, on the device


@torch.no_grad()
def encode_probe_pairs(
    policy: Any, preprocessor: Any, dataset: Any, starts: np.ndarray, columns: dict[str, np.ndarray], stride: int,
    video_backend: str | None, *, diffs: bool = False, next_frames: bool = False,
) -> tuple[Tensor, Tensor | None, Tensor | None]:
    """Latents `(N, latent_dim)`, and if asked the raw frame differences `(N, 3·S·S)` and the next frames
    `(N, 3, S, S)` in [-1, 1], at the model resolution, on the CPU; one decode of each episode."""
    size = int(policy.config.image_size)
    latents = [torch.zeros(0, int(policy.config.latent_dim))]
    diff, nxt = [torch.zeros(0, 3 * size * size)], [torch.zeros(0, 3, size, size)]
    for pair in probe_pair_chunks(policy, preprocessor, dataset, starts, columns, stride, video_backend):
        latents.append(policy.encode_latent_actions(pair)[:, 0].float().cpu())
        if diffs:
            diff.append(pixel_difference_features(pair[:, 0].cpu(), pair[:, 1].cpu()))
        if next_frames:
            nxt.append(policy._to_model(pair[:, 1:]).float().cpu()[:, 0])
    return torch.cat(latents), torch.cat(diff) if diffs else None, torch.cat(nxt) if next_frames else None


@dataclass
class ProbePairs:
    """A dataset's probe pairs, read and encoded once, for every meter that uses them (`read_probe_pairs`)."""

    stride: int
    starts: np.ndarray  # row of o_i of each pair
    columns: dict[str, np.ndarray]  # episode_index, frame_index, timestamp (+ action, observation.state)
    latents: Tensor  # (N, latent_dim); empty when the pairs lie in fewer than 2 episodes
    diffs: Tensor | None  # (N, 3·S·S) raw o_{i+s} - o_i at the model resolution, for the pixel anchor
    next_frames: Tensor | None  # (N, 3, S, S) o_{i+s} in [-1, 1], the z-only decoder's target

    @property
    def episodes(self) -> np.ndarray:
        return self.columns["episode_index"][self.starts]


def read_probe_pairs(
    policy: Any, preprocessor: Any, dataset: Any, max_pairs: int, video_backend: str | None = None, *,
    diffs: bool = True, next_frames: bool = False,
) -> ProbePairs:
    """Every pair (o_i, o_{i+stride}) inside an episode (at most `max_pairs`, evenly subsampled), each
    episode's frames decoded once: the frozen LAM's latents, and on request the frame differences and
    the next frames. Pairs in fewer than 2 episodes are not decoded (every meter gives a note then)."""
    stride = int(policy.config.frame_stride)
    features = dataset.meta.features
    wanted = ["episode_index", "frame_index", "timestamp"] + [k for k in (ACTION, STATE) if k in features]
    columns = probe_columns(dataset, wanted)
    starts = pair_starts(columns["episode_index"], columns["frame_index"], stride, max_pairs)
    encode = len(np.unique(columns["episode_index"][starts])) >= 2
    latents, diff, nxt = encode_probe_pairs(policy, preprocessor, dataset, starts if encode else starts[:0], columns, stride,
                                      video_backend, diffs=diffs, next_frames=next_frames)  # fmt: skip
    return ProbePairs(stride=stride, starts=starts, columns=columns, latents=latents, diffs=diff, next_frames=nxt)


def _pixel_features(diff: Tensor, train: Tensor, k: int) -> tuple[Tensor, int]:
    """The pixel anchor's features: PCA-k of the frame differences, fitted on the rows `train`."""
    mean, components = pca_fit(diff[train], k)
    return pca_apply(diff, mean, components), int(components.shape[0])


def _cv_block(features: Tensor | list[Tensor], target: Tensor, folds: list[Tensor], dims: int | None, names: list[str]) -> dict:
    """A probe's `cv` block from `cross_validated_ridge` (`features`: one tensor, or fold j's own);
    the headline averages the first `dims` dimensions (None = all)."""
    per_fold, pooled = cross_validated_ridge(features, target, folds)
    values = [_mean(row[:dims]) for row in per_fold]
    finite = [v for v in values if v is not None]
    return {
        "folds": len(folds),
        "pooled": _mean(pooled[:dims]),
        "std": float(np.std(finite, ddof=1)) if len(finite) > 1 else None,
        "values": values,
        "test_pairs": [int(test.sum()) for test in folds],
        "r2": _per_dim(pooled, names),
    }


def action_probe(
    policy: Any, preprocessor: Any, dataset: Any, max_pairs: int, video_backend: str | None = None,
    pairs: ProbePairs | None = None, folds: int = PROBE_FOLDS,
) -> dict[str, Any]:
    """`action_probe`, `pixel_anchor` and (with a state) `leakage_probe`, or `{"action_probe_note": why}`.

    `pairs`: the dataset's pairs already read with `read_probe_pairs(..., diffs=True)` (claw-diagnose
    shares them with the z-only decoder); by default they are read here. `folds` >= 2 adds each
    block's `cv` (k-fold over episodes, at most one fold per episode); 0 leaves it out."""
    features = dataset.meta.features
    name = getattr(dataset, "repo_id", "the dataset")
    if folds == 1 or folds < 0:
        raise ValueError(f"folds={folds}: use 0 (no cross-validation) or >= 2 folds")
    if ACTION not in features:
        return {"action_probe_note": f"no action probe: dataset {name} has no '{ACTION}' column "
                                     "(record play with claw-sim-record --mode=play --record_actions=true)"}
    if pairs is None:
        pairs = read_probe_pairs(policy, preprocessor, dataset, max_pairs, video_backend, diffs=True)
    if pairs.diffs is None:
        raise ValueError("action_probe needs the pairs' frame differences: read_probe_pairs(..., diffs=True)")
    stride, starts, columns, pair_episodes = pairs.stride, pairs.starts, pairs.columns, pairs.episodes
    if len(np.unique(pair_episodes)) < 2:
        return {"action_probe_note": f"no action probe: it needs pairs {stride} frames apart in at least 2 episodes "
                                     f"of {name} (found {len(np.unique(pair_episodes))}); select more episodes"}
    logging.info("claw-diagnose: action probe on %d pairs (stride %d)", len(starts), stride)
    z, diff = pairs.latents, pairs.diffs
    actions = torch.as_tensor(columns[ACTION], dtype=torch.float64).reshape(len(columns[ACTION]), -1)
    target = pair_targets(actions, starts, stride)
    next_state = None
    if STATE in columns:
        states = torch.as_tensor(columns[STATE], dtype=torch.float64).reshape(len(columns[STATE]), -1)
        next_state = states[torch.as_tensor(starts + stride)]
    episodes = torch.as_tensor(pair_episodes)
    train = episode_split(episodes)
    test = ~train
    names = feature_names(features[ACTION], ACTION)
    k = int(policy.config.latent_dim)

    pixels, n_components = _pixel_features(diff, train, k)
    r2 = ridge_probe(z[train], target[train], z[test], target[test])
    r2_pixels = ridge_probe(pixels[train], target[train], pixels[test], target[test])
    nn_error = nearest_neighbour_action_error(z[test], z[train], target[test], target[train])
    chance = chance_action_error(target[test], target[train])

    out: dict[str, Any] = {
        "action_probe": {
            "r2": _per_dim(r2, names),
            "mean_r2_xyz": _mean(r2[:3]),
            "nn_error": _per_dim(nn_error, names),
            "nn_error_chance": _per_dim(chance, names),
            "frame_stride": stride,
            "n_train_pairs": int(train.sum()),
            "n_test_pairs": int(test.sum()),
            "n_train_episodes": len(np.unique(pair_episodes[train.numpy()])),
            "n_test_episodes": len(np.unique(pair_episodes[test.numpy()])),
        },
        "pixel_anchor": {
            "r2": _per_dim(r2_pixels, names),
            "mean_r2_xyz": _mean(r2_pixels[:3]),
            "pca_components": n_components,
            "image_size": int(policy.config.image_size),
        },
    }
    if next_state is not None:
        state_names = feature_names(features[STATE], "state")
        leak = ridge_probe(z[train], next_state[train], z[test], next_state[test])
        leak_pixels = ridge_probe(pixels[train], next_state[train], pixels[test], next_state[test])
        out["leakage_probe"] = {
            "r2": _per_dim(leak, state_names),
            "mean_r2": _mean(leak),
            "pixel_anchor_r2": _per_dim(leak_pixels, state_names),
            "pixel_anchor_mean_r2": _mean(leak_pixels),
        }
    if folds:
        held_out = episode_folds(episodes, folds)
        pixels_of_fold = [_pixel_features(diff, ~t, k)[0] for t in held_out]
        out["action_probe"]["cv"] = _cv_block(z, target, held_out, 3, names)
        out["pixel_anchor"]["cv"] = _cv_block(pixels_of_fold, target, held_out, 3, names)
        if next_state is not None:
            out["leakage_probe"]["cv"] = _cv_block(z, next_state, held_out, None, state_names)
            out["leakage_probe"]["pixel_anchor_cv"] = _cv_block(pixels_of_fold, next_state, held_out, None, state_names)
    return out


def format_probe(result: dict[str, Any]) -> list[str]:
    """Human-readable lines of the probe keys (or the note)."""
    if "action_probe" not in result:
        return [f"  {result.get('action_probe_note', 'no action probe')}"] if "action_probe_note" in result else []

    def row(label: str, values: dict[str, float | None], extra: str = "") -> str:
        cells = "  ".join(f"{n}={'n/a' if v is None else f'{v:+.3f}'}" for n, v in values.items())
        return f"  {label:<24}{cells}{extra}"

    def fmt(v: float | None) -> str:
        return "n/a" if v is None else f"{v:+.3f}"

    ap, pa = result["action_probe"], result["pixel_anchor"]
    lines = [
        f"  action probe (stride {ap['frame_stride']}; {ap['n_train_pairs']} train / {ap['n_test_pairs']} test pairs, "
        f"{ap['n_train_episodes']} / {ap['n_test_episodes']} episodes)",
        row("action_probe R²", ap["r2"], f"  mean_r2_xyz={fmt(ap['mean_r2_xyz'])}{format_cv(ap.get('cv'))}"),
        row("pixel_anchor R²", pa["r2"],
            f"  mean_r2_xyz={fmt(pa['mean_r2_xyz'])}{format_cv(pa.get('cv'))}  (PCA {pa['pca_components']})"),
        row("NN lookup |error|", ap["nn_error"]),
        row("chance |error|", ap["nn_error_chance"]),
    ]
    if "leakage_probe" in result:
        lp = result["leakage_probe"]
        lines.append(f"  {'leakage_probe R²':<24}mean={fmt(lp['mean_r2'])}{format_cv(lp.get('cv'))} (z → next state)  "
                     f"pixel anchor mean={fmt(lp['pixel_anchor_mean_r2'])}{format_cv(lp.get('pixel_anchor_cv'))}")
    return lines


def format_cv(cv: dict[str, Any] | None) -> str:
    """` (4-fold over episodes +0.480 ± 0.020)` for a `cv` block (pooled R² ± the folds' spread), or ''."""
    if not cv or cv.get("pooled") is None:
        return ""
    spread = "" if cv.get("std") is None else f" ± {cv['std']:.3f}"
    return f" ({cv['folds']}-fold over episodes {cv['pooled']:+.3f}{spread})"
