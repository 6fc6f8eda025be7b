"""claw-relabel throughput ÷ LAM-forward-only throughput on the same batches, in one run.

1. generates a block-world dataset and a `claw` checkpoint of the chosen preset (random weights:
   speed does not depend on them);
2. times `relabel_dataset` end to end (decode through LeRobot, LAM, side files, dataset writing,
   stats) → relabel frames/s;
3. decodes the same windows up front, forms the same batches, and times only the LAM forward
   (`encode_window_pairs`) → forward frames/s.

The ratio (target ≥ 0.8) says how much decoding and writing cost on top of inference. Both wall
time and this process's CPU time are reported; on a shared CPU machine the CPU-time ratio (one
torch thread, `--num_workers 0`, so all work is in this process) is the one that is not moved by
other tenants' load.

    .venv/bin/python bench/bench_relabel.py [--preset small|paper] [--episodes 16] [--length 128]
        [--batch_size 64] [--num_workers 0] [--threads 1] [--device cpu]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

import lerobot_policy_claw  # noqa: F401
from claw_dataset_tools.relabel.job import relabel_dataset
from claw_dataset_tools.relabel.lam import encode_window_pairs, iterate_pairs, load_lam, resolve_dtype
from claw_dataset_tools.relabel.windows import WindowFrames, make_windows, read_frame_table
from claw_dataset_tools.synthetic import make_synthetic_dataset

CAMERA = "observation.images.front"


def save_claw(path: Path, preset: str) -> None:
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    cfg = ClawConfig(
        preset=preset, device="cpu", input_features={CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}
    )
    ClawPolicy(cfg).save_pretrained(path)


def forward_only(
    repo_id: str, root: Path, ckpt: Path, batch_size: int, window: int, device: str, dtype: str
) -> tuple[tuple[float, float], int]:
    """(wall, CPU) seconds of LAM forward over the relabel's batches, with every frame decoded beforehand."""
    policy = load_lam(str(ckpt), torch.device(device))
    table = read_frame_table(root)
    lengths = {int(ep): int(n) for ep, n in table.groupby("episode_index").size().items()}
    windows = make_windows(lengths, sorted(lengths), window)
    stride = policy.config.frame_stride
    frames = WindowFrames(
        LeRobotDatasetMetadata(repo_id, root=root), CAMERA, windows, table, stride, "pyav", 1e-4
    )
    loader = torch.utils.data.DataLoader(frames, batch_size=None, num_workers=0)
    pairs = list(iterate_pairs(loader, windows, stride))
    prev = torch.cat([p for _, p, _ in pairs])
    nxt = torch.cat([n for _, _, n in pairs])
    autocast = resolve_dtype(dtype, torch.device(device))
    encode_window_pairs(policy, prev[:batch_size], nxt[:batch_size], autocast)  # warm-up
    t0 = clocks()
    for i in range(0, prev.shape[0], batch_size):  # the relabel batches pairs in the same order
        encode_window_pairs(policy, prev[i : i + batch_size], nxt[i : i + batch_size], autocast)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return elapsed(t0), prev.shape[0]


def clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def elapsed(start: tuple[float, float]) -> tuple[float, float]:
    """(wall s, CPU s of this process) since `start`."""
    wall, cpu = clocks()
    return wall - start[0], cpu - start[1]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", choices=["small", "paper"], default="small")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--length", type=int, default=128)
    parser.add_argument("--batch_size", type=int, default=64)
    parser.add_argument("--window", type=int, default=256)
    parser.add_argument("--num_workers", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads on CPU")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--dtype", default="auto")
    args = parser.parse_args()
    if not args.device.startswith("cuda"):
        torch.set_num_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        root = tmp / "data"
        make_synthetic_dataset(
            root, repo_id="local/bench", num_episodes=args.episodes, episode_length=args.length
        )
        ckpt = tmp / "claw"
        save_claw(ckpt, args.preset)

        t0 = clocks()
        relabel_dataset(
            "local/bench",
            root,
            str(ckpt),
            "local/bench_latents",
            tmp / "out",
            batch_size=args.batch_size,
            device=args.device,
            dtype=args.dtype,
            num_workers=args.num_workers,
            window=args.window,
            progress=False,
        )
        relabel_s = elapsed(t0)
        n = len(pd.read_parquet(next((tmp / "out" / "data").glob("*/*.parquet"))))
        forward_s, pairs = forward_only(
            "local/bench", root, ckpt, args.batch_size, args.window, args.device, args.dtype
        )
        assert pairs == n == args.episodes * args.length
        latents = np.stack(pd.read_parquet(next((tmp / "out" / "data").glob("*/*.parquet")))["action"])
        assert np.allclose(np.linalg.norm(latents, axis=1), 1.0, atol=1e-4)

    print(
        f"device={args.device} threads={torch.get_num_threads()} preset={args.preset} frames={n} "
        f"batch={args.batch_size} workers={args.num_workers} dtype={args.dtype}"
    )
    for i, clock in enumerate(("wall", "cpu")):
        relabel_fps, forward_fps = n / relabel_s[i], pairs / forward_s[i]
        print(
            f"{clock:4s}: relabel {relabel_s[i]:7.2f} s {relabel_fps:8.1f} frames/s | LAM forward only "
            f"{forward_s[i]:7.2f} s {forward_fps:8.1f} frames/s | ratio {relabel_fps / forward_fps:.3f} (target >= 0.8)"
        )


if __name__ == "__main__":
    main()
