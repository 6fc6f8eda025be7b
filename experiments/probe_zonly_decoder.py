"""Can a *fresh* z-only decoder read the next frame from a CLAW checkpoint's latents? A leakage control.

claw-diagnose's leakage PSNR asks the checkpoint's own world model, in its z-only pass, how much z
alone says about x_{i+s}. With the adversary that world model is the opponent the LAM was trained to
fool, so a small figure can mean "z holds no future frame" or "z hides it from this one decoder";
without the adversary (`--policy.adversarial=false`) the z-only pass is never trained and the figure
says nothing. This probe asks an opponent that took no part in training: the checkpoint's frozen LAM
encodes every pair (o_i, o_{i+s}) of a training play, a new world model of the checkpoint's own
architecture and init (`build_model(config)`) is trained *only* on the z-only task (predict x_{i+s}
from z, no o_i, the checkpoint's diffusion target and parameterisation), and it is scored on
held-out play (other episodes and seeds) with the true latents against the same latents shuffled
across pairs:

- `leak_psnr`: PF-ODE sample PSNR with the true z minus with shuffled z (claw-diagnose's leakage
  PSNR, with the fresh decoder), on the same initial noise;
- `loss_gain`: 1 - (held-out z-only loss with the true z) / (with shuffled z), same t and noise:
  the share of the decoder's error that z removes.

Anchors in the same run: `next_frame_pca` (z = PCA(latent_dim) of x_{i+s} itself, standardised and
unit-normalised like `batch_l2`: a latent that is all leak) and `frame_diff_pca` (the same on
x_{i+s} - o_i, the pixel anchor of the action probe); their shuffled twin is 0 by construction.
`--action-anchor` adds `true_action`: z = the pair's true mean action (standardised, zero-padded to
latent_dim), what a latent that is exactly the action and nothing else lets a z-only decoder gain
(the gain a leak-free z still has: the action says something about where things are).

    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_zonly_decoder.py \\
        --checkpoint <run>/checkpoints/last/pretrained_model \\
        --train-root <claw-demo>/datasets/play --test-root <claw-demo>/datasets/probe_play_ur5e
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

from lerobot_claw import pca_apply, pca_fit, score_zonly_decoder, train_zonly_decoder
from lerobot_policy_claw.diagnose.action_probe import (
    pair_starts,
    pair_targets,
    probe_columns,
    probe_pair_chunks,
)


def load(checkpoint: str):
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    cfg = PreTrainedConfig.from_pretrained(checkpoint)
    cfg.device = "cpu"
    policy = ClawPolicy.from_pretrained(checkpoint, config=cfg).eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=checkpoint,
                                      preprocessor_overrides={"device_processor": {"device": "cpu"}})
    return policy, pre


@torch.no_grad()
def pairs(policy, pre, repo_id: str, root: str, max_pairs: int) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Every (o_i, o_{i+s}) pair inside an episode, evenly subsampled: (N, 2, 3, S, S) in [-1, 1], and
    the mean action of each pair's window (N, A) when the dataset has an `action` column (else None)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root)
    stride = int(policy.config.frame_stride)
    wanted = ["episode_index", "frame_index", "timestamp"] + (["action"] if "action" in ds.meta.features else [])
    cols = probe_columns(ds, wanted)
    starts = pair_starts(cols["episode_index"], cols["frame_index"], stride, max_pairs)
    # The chunks come in `starts` order.
    out = [policy._to_model(pair.cpu()) for pair in probe_pair_chunks(policy, pre, ds, starts, cols, stride, None)]
    actions = None
    if "action" in cols:
        a = torch.as_tensor(np.stack(cols["action"]), dtype=torch.float64).reshape(len(cols["action"]), -1)
        actions = pair_targets(a, starts, stride).float()
    return torch.cat(out), actions


def unit(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    return F.normalize((x - mean) / std, dim=-1)


def train_decoder(config, z_tr: torch.Tensor, y_tr: torch.Tensor, steps: int, batch: int, lr: float, seed: int):
    """A fresh world model of the checkpoint's architecture (init seeded by `seed`), trained on the z-only task only."""
    from lerobot_policy_claw.claw.modeling_claw import build_model

    torch.manual_seed(seed)
    return train_zonly_decoder(build_model(config), z_tr, y_tr, steps, batch, lr, seed=seed, betas=(0.9, 0.99))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--train-root", required=True)
    ap.add_argument("--train-repo-id", default="local/claw_demo_play")
    ap.add_argument("--test-root", required=True)
    ap.add_argument("--test-repo-id", default="local/claw_demo_probe_play_ur5e")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--batch", type=int, default=48)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--max-pairs", type=int, default=4000)
    ap.add_argument("--num-steps", type=int, default=20, help="PF-ODE steps of the sampled PSNR")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--anchors", action="store_true", help="also train the next-frame and frame-difference PCA anchors")
    ap.add_argument("--action-anchor", action="store_true",
                    help="also train on z = the pair's true mean action (standardised, zero-padded): a latent that "
                         "is the action and nothing else; needs an `action` column in both datasets")
    ap.add_argument("--only-anchors", action="store_true", help="skip the checkpoint's own latents (anchors only)")
    ap.add_argument("--own", action="store_true", help="also score the checkpoint's own world model (its z-only pass)")
    ap.add_argument("--output", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)

    policy, pre = load(args.checkpoint)
    tr, a_tr = pairs(policy, pre, args.train_repo_id, args.train_root, args.max_pairs)
    te, a_te = pairs(policy, pre, args.test_repo_id, args.test_root, args.max_pairs)
    print(f"pairs: train {len(tr)}, test {len(te)}  (stride {policy.config.frame_stride}, {tr.shape[-1]} px)")
    with torch.no_grad():
        z_tr = torch.cat([policy.model.encode(tr[i:i + 256]) for i in range(0, len(tr), 256)])[:, 0]
        z_te = torch.cat([policy.model.encode(te[i:i + 256]) for i in range(0, len(te), 256)])[:, 0]
    y_tr, y_te = tr[:, 1], te[:, 1]
    k = int(policy.config.latent_dim)
    latents = {"claw": (z_tr, z_te)}
    if args.anchors:
        for name, f_tr, f_te in (("next_frame_pca", y_tr, y_te), ("frame_diff_pca", y_tr - tr[:, 0], y_te - te[:, 0])):
            mean, comps = pca_fit(f_tr.flatten(1).double(), k)
            p_tr, p_te = pca_apply(f_tr.flatten(1).double(), mean, comps), pca_apply(f_te.flatten(1).double(), mean, comps)
            mu, sd = p_tr.mean(0), p_tr.std(0).clamp_min(1e-8)
            latents[name] = (unit(p_tr, mu, sd).float(), unit(p_te, mu, sd).float())

    if args.action_anchor:
        if a_tr is None or a_te is None:
            raise SystemExit("--action-anchor needs an `action` column in both datasets: train on the play "
                             "recorded with its actions (<claw-demo>/datasets/play_actions, local/claw_demo_play_actions)")
        mu, sd = a_tr.mean(0), a_tr.std(0).clamp_min(1e-8)

        def embed(a: torch.Tensor) -> torch.Tensor:  # standardised true action, zero-padded to latent_dim
            return F.pad((a - mu) / sd / math.sqrt(a.shape[1]), (0, k - a.shape[1]))

        latents["true_action"] = (embed(a_tr), embed(a_te))
    if args.only_anchors:
        del latents["claw"]
    results: dict[str, dict] = {}
    if args.own:
        results["own_world_model"] = score_zonly_decoder(policy.model, z_te, y_te, args.num_steps, args.seed)
        print("own_world_model", json.dumps({k: round(v, 4) for k, v in results["own_world_model"].items()}))
    for name, (a, b) in latents.items():
        t0 = time.time()
        model = train_decoder(policy.config, a, y_tr, args.steps, args.batch, args.lr, args.seed)
        results[name] = {**score_zonly_decoder(model, b, y_te, args.num_steps, args.seed), "train_s": round(time.time() - t0, 1)}
        print(name, json.dumps({k: round(v, 4) for k, v in results[name].items()}), flush=True)
    finite = all(math.isfinite(r["leak_psnr"]) for r in results.values())
    results["args"] = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    results["adversarial"] = bool(policy.config.adversarial)
    if args.output:
        args.output.write_text(json.dumps(results, indent=2) + "\n")
    if not finite:
        raise SystemExit("non-finite result")


if __name__ == "__main__":
    main()
