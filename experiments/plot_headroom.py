"""Draw the privileged cloner's data-efficiency curves from `probe_bc_privileged.py` rows (issue 37).

Reads JSON lines (the probe's own output line, or a wrapper's `{"row": ...}`), keeps the rows of one
task, layout, number of task videos, proxy R^2 and training seed, and draws mean progress against
the number K of labelled demos, one line per arm, with 95 % intervals (normal approximation,
1.96 SEM over the held-out trials). Needs matplotlib (`pip install matplotlib`).

    .venv/bin/python experiments/plot_headroom.py rows.jsonl --layout wide --out docs/images/headroom_wide.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def load_rows(paths: list[Path]) -> list[dict]:
    rows = []
    for path in paths:
        for line in path.read_text().splitlines():
            if line.strip():
                obj = json.loads(line)
                row = obj.get("row", obj)
                if row:
                    rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rows", nargs="+", type=Path)
    ap.add_argument("--task", default="push_duck")
    ap.add_argument("--layout", default="wide")
    ap.add_argument("--pretrain_videos", type=int, default=200)
    ap.add_argument("--proxy_r2", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--arms", default="scratch,proxy_frozen,oracle_frozen,oracle_whole")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise SystemExit("plot_headroom.py needs matplotlib: .venv/bin/pip install matplotlib") from err

    keep = [r for r in load_rows(args.rows) if r["task"] == args.task and r["layout"] == args.layout
            and r.get("pretrain_videos") == args.pretrain_videos and r.get("proxy_r2") == args.proxy_r2
            and r["seed"] == args.seed]
    by_k = {r["demos"]: r for r in keep}  # a later row of the same K replaces an earlier one
    if not by_k:
        raise SystemExit(f"no rows for task={args.task} layout={args.layout} N={args.pretrain_videos} "
                         f"proxy_r2={args.proxy_r2} seed={args.seed} in {[str(p) for p in args.rows]}")
    ks = sorted(by_k)
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
    for arm in args.arms.split(","):
        pts = [(k, by_k[k]["arms"][arm]) for k in ks if arm in by_k[k]["arms"]]
        if not pts:
            continue
        x = [k for k, _ in pts]
        m = [a["mean"] for _, a in pts]
        h = [1.96 * a["sem"] for _, a in pts]
        label = arm if arm != "proxy_frozen" else f"proxy_frozen (R² {args.proxy_r2})"
        ax.errorbar(x, m, yerr=h, marker="o", capsize=3, label=label)
    n = by_k[ks[0]]["arms"]["scratch"]["n"] if "scratch" in by_k[ks[0]]["arms"] else "?"
    ax.set_xlabel("labelled demos K")
    ax.set_ylabel(f"progress on held-out seeds (n = {n})")
    ax.set_xticks(ks)
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(f"privileged cloner, {args.task}, {args.layout}, {args.pretrain_videos} task videos", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out} (K = {ks})")


if __name__ == "__main__":
    main()
