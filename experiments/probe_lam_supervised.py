"""Can the LAM's ViT learn motion at all at CPU scale? A supervised control experiment.

Trains the `LatentActionModel` plus a linear read-out to regress the block world's true 2-D action
from a frame pair (an easier problem than CLAW's: the target is given, no world model in the loop)
and prints R² on training pairs / held-out episodes. If this cannot rise above 0 in N steps, the
unsupervised joint training cannot either, whatever the world model does.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_lam_supervised.py --init mimetic --speed 4
    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_lam_supervised.py --init vit --speed 4
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F
from probe_claw_learning import block_world_clips

from lerobot_claw import LatentActionModel


def r2(pred: torch.Tensor, y: torch.Tensor) -> float:
    return float(1 - (pred - y).pow(2).sum() / (y - y.mean(0)).pow(2).sum())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--init", default="mimetic", choices=["mimetic", "vit"])
    p.add_argument("--size", type=int, default=16)
    p.add_argument("--speed", type=float, default=None, help="pixels per step (default size/16)")
    p.add_argument("--dim", type=int, default=48)
    p.add_argument("--depth", type=int, default=2)
    p.add_argument("--heads", type=int, default=4)
    p.add_argument("--episodes", type=int, default=64)
    p.add_argument("--steps", type=int, default=1200)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    kw = {"length": 40, "size": args.size, "c": 1, "speed": args.speed}
    train, train_y = block_world_clips(args.seed, args.episodes, **kw)
    held, held_y = block_world_clips(args.seed + 1000, 4, **kw)
    train_y, held_y = train_y[:, 0], held_y[:, 0]
    lam = LatentActionModel(
        image_size=args.size, patch_size=4, dim=args.dim, depth=args.depth, heads=args.heads, init=args.init
    )
    readout = torch.nn.Linear(lam.latent_dim, 2)
    opt = torch.optim.AdamW([*lam.parameters(), *readout.parameters()], lr=args.lr, betas=(0.9, 0.99))
    gen = torch.Generator().manual_seed(args.seed)
    start = time.perf_counter()
    print(f"{vars(args)}; {len(train)} training pairs, {len(held)} held-out")
    for step in range(1, args.steps + 1):
        idx = torch.randint(len(train), (args.batch,), generator=gen)
        loss = F.mse_loss(readout(lam(train[idx, 0], train[idx, 1])), train_y[idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % (args.steps // 4) == 0 or step == args.steps:
            with torch.no_grad():
                fit = r2(readout(lam(train[:300, 0], train[:300, 1])), train_y[:300])
                gen_r2 = r2(readout(lam(held[:, 0], held[:, 1])), held_y)
            print(f"step {step:5d} {time.perf_counter() - start:5.0f}s  R² train {fit:.2f}  held-out {gen_r2:.2f}", flush=True)


if __name__ == "__main__":
    main()
