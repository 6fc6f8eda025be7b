"""`claw-diagnose --zonly_decoder_steps=N`: the fresh z-only decoder leakage meter on a dataset.

Every pair (o_i, o_{i+s}) inside an episode (s = the checkpoint's `frame_stride`; at most
`max_pairs`, evenly subsampled) is read with the checkpoint's own pre-processor and encoded by its
frozen LAM (`action_probe.read_probe_pairs`: claw-diagnose reads them once for this meter and the
action probe). The first three quarters of the episodes train a *new* world model of the checkpoint's
architecture (`build_model(config)`, a fresh init per decoder seed) on the z-only task only, with
the checkpoint's learning rate and betas; the last quarter scores it, true z against shuffled z
(`lerobot_claw.zonly_decoder`). The checkpoint's own world model is scored on the same held-out
pairs beside it. No `action` column is needed: the meter reads only frames.

Result (docs/reference/claw-diagnose.md, "Fresh z-only decoder"): `zonly_decoder` with the mean and spread over the
decoder seeds of `leak_psnr` and `loss_gain`, each seed's figures, and `own_leak_psnr` /
`own_loss_gain`; or `zonly_decoder_note` saying why it did not run.
"""

from __future__ import annotations

import logging
import statistics
import time
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from lerobot_claw import CLAW, DeterministicFDM, episode_split, score_zonly_decoder, train_zonly_decoder
from lerobot_policy_claw.diagnose.action_probe import ProbePairs, read_probe_pairs


def _spread(values: list[float]) -> float:
    return statistics.stdev(values) if len(values) > 1 else 0.0


def zonly_decoder_probe(
    policy: Any,
    preprocessor: Any,
    dataset: Any,
    steps: int,
    seeds: int,
    batch_size: int,
    max_pairs: int,
    num_steps: int,
    seed: int = 0,
    video_backend: str | None = None,
    pairs: ProbePairs | None = None,
) -> dict[str, Any]:
    """`{"zonly_decoder": ...}` after training `seeds` fresh decoders for `steps` steps each, or
    `{"zonly_decoder_note": why}` when the checkpoint or the dataset cannot give the meter.

    `pairs`: the dataset's pairs already read with `read_probe_pairs(..., next_frames=True)`
    (claw-diagnose shares them with the action probe); by default they are read here."""
    from lerobot_policy_claw.claw.modeling_claw import build_model

    name = getattr(dataset, "repo_id", "the dataset")
    # A DeterministicFDM (LAPO, AdaWorld stage 1) is a CLAW subclass without diffusion: no z-only pass to train.
    if not isinstance(policy.model, CLAW) or isinstance(policy.model, DeterministicFDM):
        return {"zonly_decoder_note": f"no z-only decoder: objective {policy.config.objective!r} has no diffusion "
                                      "world model (it needs the claw objective, or adaworld stage 2)"}
    if pairs is None:
        pairs = read_probe_pairs(policy, preprocessor, dataset, max_pairs, video_backend, diffs=False, next_frames=True)
    if pairs.next_frames is None:
        raise ValueError("zonly_decoder_probe needs the pairs' next frames: read_probe_pairs(..., next_frames=True)")
    stride, starts, pair_episodes = pairs.stride, pairs.starts, pairs.episodes
    if len(np.unique(pair_episodes)) < 2:
        return {"zonly_decoder_note": f"no z-only decoder: it needs pairs {stride} frames apart in at least 2 "
                                      f"episodes of {name} (found {len(np.unique(pair_episodes))}); select more episodes"}
    logging.info("claw-diagnose: z-only decoder on %d pairs (stride %d), %d seeds x %d steps",
                 len(starts), stride, seeds, steps)  # fmt: skip
    z, frames = pairs.latents, pairs.next_frames
    train = episode_split(torch.as_tensor(pair_episodes))
    test = ~train
    if int(test.sum()) < 2:
        return {"zonly_decoder_note": f"no z-only decoder: the held-out episodes of {name} give {int(test.sum())} "
                                      "pair(s); it needs at least 2 to shuffle latents across"}
    device = policy.train_step.device
    config = policy.config
    per_seed = []
    for k in range(seeds):
        t0 = time.monotonic()
        torch.manual_seed(seed + k)  # the fresh world model's init
        decoder = build_model(config).to(device)
        with tqdm(total=steps, desc=f"z-only decoder {k + 1}/{seeds}", unit="step", leave=False) as bar:
            train_zonly_decoder(decoder, z[train], frames[train], steps, batch_size, config.optimizer_lr,
                                seed=seed + k, betas=tuple(config.optimizer_betas), progress=lambda _: bar.update())  # fmt: skip
        figures = score_zonly_decoder(decoder, z[test], frames[test], num_steps, seed=seed + k)
        per_seed.append({"seed": seed + k, **figures, "train_s": round(time.monotonic() - t0, 1)})
        del decoder
    own = score_zonly_decoder(policy.model, z[test], frames[test], num_steps, seed=seed)
    leaks, gains = [r["leak_psnr"] for r in per_seed], [r["loss_gain"] for r in per_seed]
    return {
        "zonly_decoder": {
            "leak_psnr": statistics.fmean(leaks),
            "leak_psnr_std": _spread(leaks),
            "loss_gain": statistics.fmean(gains),
            "loss_gain_std": _spread(gains),
            "own_leak_psnr": own["leak_psnr"],
            "own_loss_gain": own["loss_gain"],
            "per_seed": per_seed,
            "steps": steps,
            "batch_size": batch_size,
            "lr": float(config.optimizer_lr),
            "num_steps": num_steps,
            "frame_stride": stride,
            "n_train_pairs": int(train.sum()),
            "n_test_pairs": int(test.sum()),
            "n_train_episodes": len(np.unique(pair_episodes[train.numpy()])),
            "n_test_episodes": len(np.unique(pair_episodes[test.numpy()])),
        }
    }


def format_zonly(result: dict[str, Any]) -> list[str]:
    """Human-readable lines of `zonly_decoder` (or its note); none when the meter was not asked for."""
    if "zonly_decoder" not in result:
        return [f"  {result['zonly_decoder_note']}"] if "zonly_decoder_note" in result else []
    zd = result["zonly_decoder"]
    return [
        f"  z-only decoder (fresh, {len(zd['per_seed'])} seeds x {zd['steps']} steps; {zd['n_train_pairs']} train / "
        f"{zd['n_test_pairs']} test pairs, {zd['n_train_episodes']} / {zd['n_test_episodes']} episodes)",
        f"  {'zonly_decoder leak':<24}{zd['leak_psnr']:+.3f} ± {zd['leak_psnr_std']:.3f} dB  "
        f"loss_gain={zd['loss_gain']:+.3f} ± {zd['loss_gain_std']:.3f}",
        f"  {'own world model leak':<24}{zd['own_leak_psnr']:+.3f} dB  loss_gain={zd['own_loss_gain']:+.3f}",
    ]
