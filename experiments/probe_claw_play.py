"""Do CLAW latents carry the action on the simulated tabletop? A minutes-long control loop.

Trains `lerobot_claw.CLAW` directly (no lerobot-train, no dataset files) on action-free UR5e + hand
play rendered by the project's simulator and play operator (the seeds claw-demo's play uses), then
probes the latents on *held-out* UR5e play recorded with its actions (seeds no preset uses):

- `R² dx/dy/dz`: ridge probe from z to the mean action of each pair window, fit on the first 3/4
  of the probe episodes, scored on the last 1/4 (the metric of `claw-diagnose`'s action_probe).
- `pix`: the same probe on PCA(latent_dim) of the raw frame difference at the model resolution
  (the pixel anchor; PCA fitted on the probe's training episodes).
- `leak`: ridge R² of z against the *next absolute* end-effector position (what a z that encodes
  the future frame carries), beside the pixel anchor of the same.
- ΔPSNR, leakage PSNR, rank: `lerobot_policy_claw.claw.diagnostics.compute_meters` on held-out clips.
`--supervised` trains the same LAM with a linear head on the true actions of the training play
instead: the ceiling of this LAM at this budget.
`--train-from <claw-demo>/datasets/play` / `--probe-from <claw-demo>/datasets/probe_play_ur5e`
train / probe on the decoded AV1 video of claw-demo's datasets (the same seeds, so the same
episodes) instead of the rendered arrays: what lerobot-train and claw-diagnose see.
`--ema-decay` also probes weight averages of the LAM (the live run is unchanged: paired);
`--oracle-z --oracle-drop I` feeds the world model the true action with dimension I zeroed, to
measure what each action axis is worth to it (docs/log/2026-12-17-probe-gap-act-width.md, section 7).

    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_claw_play.py --steps 2000
    OMP_NUM_THREADS=1 .venv/bin/python experiments/probe_claw_play.py --steps 2000 --lam-tokens fusion --supervised

Rendered play is cached under --cache (default /tmp/claw_play_cache), one file per MuJoCo version.
"""

from __future__ import annotations

import argparse
import copy
import math
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

from lerobot_claw import CLAW, VPSDE, LatentActionModel, UViT, adversarial_weight, effective_rank, psnr
from lerobot_claw.lam_view import shift_clips
from lerobot_claw.probes import cross_validated_ridge, episode_folds, pca_apply, pca_fit, ridge_probe
from lerobot_policy_claw.claw.diagnostics import compute_meters
from lerobot_policy_claw.claw.processor_claw import resize_frames

TRAIN_SEEDS = {"ur5e": 100_000, "hand": 200_000}  # claw-demo's play seeds
PROBE_SEED = 900_000


def render_play(embodiment: str, first_seed: int, episodes: int, steps: int, cache: Path) -> dict[str, np.ndarray]:
    """frames (E, T, 64, 64, 3) uint8, actions (E, T, 4) (action t moves frame t to t+1), ee (E, T, 3)."""
    import mujoco  # another MuJoCo release simulates other play from the same seeds: never mix their caches

    path = cache / f"{embodiment}-{first_seed}-{episodes}x{steps}-mujoco{mujoco.__version__}.npz"
    if path.exists():
        return dict(np.load(path))
    from claw_sim.env import ClawTabletopEnv
    from claw_sim.teleop import run_play

    env = ClawTabletopEnv("push_duck", image_size=64, embodiment=embodiment)
    frames, actions, ee = [], [], []
    for k in range(episodes):
        f, a, e = [], [], []

        def keep(obs, action, f=f, a=a, e=e):
            f.append(obs["pixels"]["front"])
            a.append(np.asarray(action, np.float32))
            e.append(env.ee_pos.copy())

        run_play(env, first_seed + k, steps, on_step=keep)
        frames.append(np.stack(f)), actions.append(np.stack(a)), ee.append(np.stack(e))
    env.close()
    out = {"frames": np.stack(frames), "actions": np.stack(actions), "ee": np.stack(ee).astype(np.float32)}
    cache.mkdir(parents=True, exist_ok=True)
    np.savez(path, **out)
    return out


def decoded_play(root: Path, backend: str) -> np.ndarray:
    """Every episode's camera frames of a claw-sim-record dataset, decoded by LeRobot: (E, T, H, W, 3) uint8.

    The frames lerobot-train and claw-diagnose see (the recorded AV1 video), for the controlled
    comparison with the rendered arrays (`--train-from`, `--probe-from`)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/probe_claw_play", root=root, video_backend=backend)
    key = "observation.images.front"
    episodes: dict[int, list[np.ndarray]] = {}
    for i in range(len(ds)):
        item = ds[i]
        img = (item[key].permute(1, 2, 0).numpy() * 255.0).round().astype(np.uint8)
        episodes.setdefault(int(item["episode_index"]), []).append(img)
    lengths = {len(v) for v in episodes.values()}
    if len(lengths) != 1:
        raise ValueError(f"{root}: episodes of different lengths {sorted(lengths)}; record them with one --play_steps")
    return np.stack([np.stack(episodes[k]) for k in sorted(episodes)])


def decoded_like(root: Path, rendered: np.ndarray, backend: str) -> np.ndarray:
    """`decoded_play(root)`, checked to hold the same episodes as `rendered` (shape) and how far apart they are."""
    decoded = decoded_play(root, backend)
    if decoded.shape != rendered.shape:
        raise ValueError(f"{root}: frames {decoded.shape}, the rendered play {rendered.shape}; record it with the same seeds")
    print(f"frames decoded from {root}: mean |decoded - rendered| "
          f"{np.abs(decoded.astype(np.float32) - rendered).mean():.2f} / 255", flush=True)
    return decoded


def to_model(frames: np.ndarray, size: int) -> torch.Tensor:
    """(E, T, H, W, 3) uint8 -> (E, T, 3, size, size) in [-1, 1], resized as the claw processor does."""
    x = torch.from_numpy(frames).permute(0, 1, 4, 2, 3).float() / 255.0
    return resize_frames(x, size) * 2.0 - 1.0


def clips_of(frames: torch.Tensor, c: int, stride: int) -> torch.Tensor:
    """Every window of c+1 frames `stride` apart inside an episode: (N, c+1, 3, H, W)."""
    e, t = frames.shape[:2]
    span = c * stride
    idx = torch.arange(0, span + 1, stride)
    return torch.stack([frames[k, s + idx] for k in range(e) for s in range(t - span)])


def pairs_of(frames: torch.Tensor, actions: torch.Tensor, ee: torch.Tensor, stride: int) -> dict[str, torch.Tensor]:
    """All (o_i, o_{i+stride}) pairs of each episode with the mean action over the window and the
    next absolute end-effector position; `episode` is the pair's episode index."""
    e, t = frames.shape[:2]
    prev, nxt, act, ee_next, ep = [], [], [], [], []
    for k in range(e):
        for s in range(t - stride):
            prev.append(frames[k, s]), nxt.append(frames[k, s + stride])
            act.append(actions[k, s : s + stride, :3].mean(0)), ee_next.append(ee[k, s + stride]), ep.append(k)
    return {"prev": torch.stack(prev), "next": torch.stack(nxt), "action": torch.stack(act),
            "ee_next": torch.stack(ee_next), "episode": torch.tensor(ep)}  # fmt: skip


class Probe:
    """The held-out probe set and its anchors (computed once)."""

    def __init__(self, pairs: dict[str, torch.Tensor], latent_dim: int):
        n_eps = int(pairs["episode"].max()) + 1
        self.train = pairs["episode"] < math.ceil(0.75 * n_eps)
        self.pairs = pairs
        diff = (pairs["next"] - pairs["prev"]).flatten(1)
        mean, components = pca_fit(diff[self.train], latent_dim)
        f_tr, f_te = pca_apply(diff[self.train], mean, components), pca_apply(diff[~self.train], mean, components)
        self.pixel = self.r2(f_tr, f_te, "action")
        self.pixel_leak = self.r2(f_tr, f_te, "ee_next")
        self.pixel_knn = self.knn_r2(f_tr, f_te, "action")

    def r2(self, f_tr: torch.Tensor, f_te: torch.Tensor, key: str) -> torch.Tensor:
        y = self.pairs[key]
        return ridge_probe(f_tr, y[self.train], f_te, y[~self.train])

    @torch.no_grad()
    def latents(self, lam: LatentActionModel) -> torch.Tensor:
        was = lam.training
        lam.eval()
        z = torch.cat([lam(p, n) for p, n in zip(self.pairs["prev"].split(256), self.pairs["next"].split(256))])
        lam.train(was)
        return z

    def knn_r2(self, f_tr: torch.Tensor, f_te: torch.Tensor, key: str, k: int = 10) -> torch.Tensor:
        """Held-out R² of k-nearest-neighbour regression (standardised features): a nonlinear read-out,
        to tell 'the action is not in z' from 'the action is in z, but not linearly'."""
        y = self.pairs[key]
        y_tr, y_te = y[self.train].double(), y[~self.train].double()
        mean, std = f_tr.mean(0), f_tr.std(0).clamp_min(1e-8)
        a, b = ((f_tr - mean) / std).double(), ((f_te - mean) / std).double()
        idx = torch.cdist(b, a).topk(k, largest=False).indices
        pred = y_tr[idx].mean(1)
        return (1 - ((pred - y_te) ** 2).sum(0) / ((y_te - y_te.mean(0)) ** 2).sum(0)).float()

    def cv_r2(self, z: torch.Tensor, keys: tuple[str, ...], folds: int) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Pooled out-of-fold R² over `folds` episode folds (claw-diagnose's `cv` figure) of z and of
        the pixel anchor (its PCA refitted on each fold's train rows): key -> `(z (D,), pixel (D,))`."""
        tests = episode_folds(self.pairs["episode"], folds)
        diff = (self.pairs["next"] - self.pairs["prev"]).flatten(1)
        pixels = [pca_apply(diff, *pca_fit(diff[~test], z.shape[1])) for test in tests]
        return {key: (cross_validated_ridge(z, self.pairs[key], tests)[1], cross_validated_ridge(pixels, self.pairs[key], tests)[1])
                for key in keys}  # fmt: skip

    def measure(self, lam: LatentActionModel) -> dict[str, torch.Tensor]:
        z = self.latents(lam)
        return {"action": self.r2(z[self.train], z[~self.train], "action"),
                "knn": self.knn_r2(z[self.train], z[~self.train], "action"),
                "leak": self.r2(z[self.train], z[~self.train], "ee_next"), "erank": effective_rank(z)}  # fmt: skip


def fmt(r2: torch.Tensor, digits: int = 2) -> str:
    return "/".join(f"{v:.{digits}f}" for v in r2.tolist()) + f" (mean {float(r2.mean()):.{digits}f})"


@torch.no_grad()
def x0_meter(model: CLAW, clip: torch.Tensor, t_val: float = 0.5) -> tuple[float, float]:
    """One-step x0 PSNR with the clip's latents and with latents rolled across the batch."""
    was = model.training
    model.eval()
    gen = torch.Generator().manual_seed(0)
    first, x0 = clip[:, 0], clip[:, 1:]
    target = model.to_target(x0, first)
    z = model.encode(clip)
    t = torch.full((len(clip),), t_val)
    noise = torch.randn(x0.shape, generator=gen)
    x_t = model.sde.add_noise(target, t, noise)
    a, s = math.exp(float(model.sde.log_mean_coeff(t[:1]))), float(model.sde.sigma(t[:1]))
    out = []
    for zz in (z, z.roll(1, 0)):
        eps = model.eps_from_output(model.world_model(x_t, t, zz, first), x_t, t)
        out.append(float(psnr(model.from_target((x_t - s * eps) / a, first).flatten(0, 1), x0.flatten(0, 1)).mean()))
    model.train(was)
    return out[0], out[1]


def deterministic_loss(model: CLAW, clip: torch.Tensor) -> dict[str, torch.Tensor]:
    first = clip[:, 0]
    target = model.to_target(clip[:, 1:], first)
    z = model.encode(clip)
    t = torch.ones(len(clip))
    pred = model.world_model(torch.zeros_like(target), t, z, first)
    return {"loss": F.mse_loss(pred, target)}


@torch.no_grad()
def deterministic_meter(model: CLAW, clip: torch.Tensor) -> tuple[float, float]:
    was = model.training
    model.eval()
    first, x0 = clip[:, 0], clip[:, 1:]
    z = model.encode(clip)
    t = torch.ones(len(clip))
    out = []
    for zz in (z, z.roll(1, 0)):
        pred = model.world_model(torch.zeros_like(x0), t, zz, first)
        out.append(float(psnr(model.from_target(pred, first).flatten(0, 1), x0.flatten(0, 1)).mean()))
    model.train(was)
    return out[0], out[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=16)
    p.add_argument("--patch", type=int, default=4)
    p.add_argument("--lam-patch", type=int, default=None, help="the LAM's patch side (default: --patch)")
    p.add_argument("--stride", type=int, default=1)
    p.add_argument("--c", type=int, default=2)
    p.add_argument("--lam-dim", type=int, default=48)
    p.add_argument("--lam-depth", type=int, default=2)
    p.add_argument("--wm-dim", type=int, default=64)
    p.add_argument("--wm-depth", type=int, default=2)
    p.add_argument("--heads", type=int, default=4)
    p.add_argument("--latent-dim", type=int, default=32)
    p.add_argument("--lam-tokens", default="separate", choices=["separate", "fusion"])
    p.add_argument("--no-lam-position", action="store_true", help="LAM without its spatial positional embedding")
    p.add_argument("--latent-norm", default="l2", choices=["l2", "batch_l2"])
    p.add_argument("--conditioning", default="token", choices=["token", "adaln"])
    p.add_argument("--target", default="frame", choices=["frame", "residual"])
    p.add_argument("--residual-scale", type=float, default=0.1)
    p.add_argument("--loss-weighting", default="none", choices=["none", "min_snr"])
    p.add_argument("--min-snr-gamma", type=float, default=5.0)
    p.add_argument("--prediction", default="eps", choices=["eps", "v"])
    p.add_argument("--time-power", type=float, default=1.0, help="training t density ∝ t^(p-1) (1: uniform, the paper's)")
    p.add_argument("--delta-max", type=float, default=1.0, help="scale of the δ schedule (1: the paper's, δ → 1)")
    p.add_argument("--lam-shift", type=int, default=0, help="train the LAM on clips shifted by up to this many px (same shift per clip)")
    p.add_argument("--lam-shift-start", type=int, default=0, help="--lam-shift from this step on (a curriculum)")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--eval-every", type=int, default=500)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--sampling", default="replacement", choices=["replacement", "epoch"],
                   help="clip indices drawn with replacement, or a shuffled pass per epoch (lerobot-train's sampler)")
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--lam-lr-mult", type=float, default=1.0)
    p.add_argument("--wd", type=float, default=0.03)
    p.add_argument("--betas", type=float, nargs=2, default=(0.9, 0.99))
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--lr-schedule", default="constant", choices=["constant", "cosine"],
                   help="after the warm-up: constant (the policy's default) or LeRobot's cosine decay")
    p.add_argument("--lr-final-ratio", type=float, default=0.1, help="cosine: the last step's lr ÷ --lr")
    p.add_argument("--clip-grad", type=float, default=1.0)
    p.add_argument("--ema-decay", type=float, nargs="*", default=[],
                   help="also probe an exponential moving average of the LAM's weights at each of these decays "
                        "(the live LAM trains as without; each report adds one line per decay)")
    p.add_argument("--no-adversarial", action="store_true")
    p.add_argument("--adversarial-steps", type=int, default=None, help="δ schedule length (default: --steps)")
    p.add_argument("--adversarial-delay", type=int, default=0,
                   help="δ = 0 for this many steps (the z-only pass still trains), then the schedule starts")
    p.add_argument("--supervised", action="store_true", help="LAM + linear head on the true actions (the ceiling)")
    p.add_argument("--deterministic", action="store_true",
                   help="control: the world model as a deterministic decoder (input zeros at t=1, output read as the target, MSE)")
    p.add_argument("--oracle-z", action="store_true",
                   help="world model fed the true actions as z (unit-norm embedding): can it use an action at all?")
    p.add_argument("--oracle-drop", type=int, nargs="*", default=[],
                   help="--oracle-z: zero these action dimensions (0 dx, 1 dy, 2 dz, 3 gripper) of the true z")
    p.add_argument("--train-episodes", type=int, default=20, help="per embodiment")
    p.add_argument("--play-steps", type=int, default=100)
    p.add_argument("--probe-episodes", type=int, default=16)
    p.add_argument("--ode-steps", type=int, default=20)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", type=Path, default=Path("/tmp/claw_play_cache"))
    p.add_argument("--train-from", type=Path, default=None,
                   help="train on this claw-sim-record play dataset's decoded video instead of the rendered arrays "
                        "(claw-demo's datasets/play: the same seeds)")
    p.add_argument("--probe-from", type=Path, default=None,
                   help="probe on this dataset's decoded video (claw-demo's datasets/probe_play_ur5e: the same seeds); "
                        "actions and end-effector positions stay the rendered run's")
    p.add_argument("--video-backend", default="torchcodec", help="decoder for --train-from / --probe-from")
    p.add_argument("--probe-folds", type=int, default=0,
                   help="also print the final action and leak probes cross-validated over this many episode folds "
                        "(claw-diagnose --probe_folds: pooled out-of-fold R²); 0 = off")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    t0 = time.perf_counter()
    train_raw = [render_play(e, s, args.train_episodes, args.play_steps, args.cache) for e, s in TRAIN_SEEDS.items()]
    probe_raw = render_play("ur5e", PROBE_SEED, args.probe_episodes, args.play_steps, args.cache)
    if args.train_from is not None:
        # The same episodes in the same order (ur5e, then hand, as claw-demo merges them): the rendered
        # run's actions stay the targets of --supervised / --oracle-z.
        rendered = np.concatenate([r["frames"] for r in train_raw])
        train_raw = [{"frames": decoded_like(args.train_from, rendered, args.video_backend),
                      "actions": np.concatenate([r["actions"] for r in train_raw])}]
    train_frames = [to_model(r["frames"], args.size) for r in train_raw]
    train = torch.cat([clips_of(f, args.c, args.stride) for f in train_frames])
    probe_frames = to_model(probe_raw["frames"], args.size)
    probe_actions, probe_ee = torch.from_numpy(probe_raw["actions"]), torch.from_numpy(probe_raw["ee"])
    pairs = pairs_of(probe_frames, probe_actions, probe_ee, args.stride)
    probe = Probe(pairs, args.latent_dim)
    probe_dec = None  # the same probe on the decoded video of the same episodes (--probe-from)
    if args.probe_from is not None:
        decoded = decoded_like(args.probe_from, probe_raw["frames"], args.video_backend)
        probe_dec = Probe(pairs_of(to_model(decoded, args.size), probe_actions, probe_ee, args.stride), args.latent_dim)
        print(f"decoded probe: pixel anchor R² {fmt(probe_dec.pixel)}", flush=True)
    held = clips_of(probe_frames, args.c, args.stride)
    held = held[torch.randperm(len(held), generator=torch.Generator().manual_seed(1))[:32]]
    print(f"data {time.perf_counter() - t0:.0f}s: {len(train)} training clips, {len(pairs['prev'])} probe pairs "
          f"({int(probe.train.sum())} fit / {int((~probe.train).sum())} scored); pixel anchor R² {fmt(probe.pixel)}, "
          f"pixel leak R² {fmt(probe.pixel_leak)}, pixel kNN R² {fmt(probe.pixel_knn)}", flush=True)  # fmt: skip

    common = {"image_size": args.size, "patch_size": args.patch, "latent_dim": args.latent_dim}
    lam = LatentActionModel(dim=args.lam_dim, depth=args.lam_depth, heads=args.heads, tokens=args.lam_tokens,
                           latent_norm=args.latent_norm, spatial_position=not args.no_lam_position,
                           **common | {"patch_size": args.lam_patch or args.patch})
    wm = UViT(dim=args.wm_dim, depth=args.wm_depth, heads=args.heads, max_actions=max(args.c, 2),
              action_conditioning=args.conditioning, **common)  # fmt: skip
    model = CLAW(lam, wm, VPSDE(), target=args.target, residual_scale=args.residual_scale,
                 loss_weighting=args.loss_weighting, min_snr_gamma=args.min_snr_gamma,
                 prediction=args.prediction)
    if args.time_power != 1.0:  # t = t_eps + (1 - t_eps) u^(1/p): density ∝ t^(p-1), more weight on high noise
        sde, power = model.sde, args.time_power

        def skewed_time(n, generator=None, device=None):
            u = torch.rand(n, generator=generator, device=device if generator is None else generator.device)
            return (sde.t_eps + (1.0 - sde.t_eps) * u.pow(1.0 / power)).to(device)

        sde.sample_time = skewed_time
    current_step = 0
    if args.lam_shift > 0:  # the LAM sees each training clip translated by one random (dy, dx): motion survives, place does not
        plain_encode, shift = model.encode, args.lam_shift

        def shifted_encode(frames: torch.Tensor) -> torch.Tensor:
            if not model.training or current_step <= args.lam_shift_start:
                return plain_encode(frames)
            return plain_encode(shift_clips(frames, shift))

        model.encode = shifted_encode
    head = torch.nn.Linear(args.latent_dim, 3)
    if args.supervised or args.oracle_z:
        # The true actions of the training play (ur5e and hand), one target per transition of each clip.
        acts = [torch.from_numpy(r["actions"][..., :3 if args.supervised else 4]) for r in train_raw]
        span = args.c * args.stride
        targets = torch.cat([
            torch.stack([torch.stack([a[k, s + j * args.stride : s + (j + 1) * args.stride].mean(0) for j in range(args.c)])
                         for k in range(a.shape[0]) for s in range(a.shape[1] - span)]) for a in acts])  # fmt: skip
    if args.supervised:
        params = [{"params": lam.parameters()}, {"params": head.parameters()}]
    else:
        params = [{"params": lam.parameters(), "lr": args.lr * args.lam_lr_mult}, {"params": wm.parameters()}]
    opt = torch.optim.AdamW(params, lr=args.lr, betas=tuple(args.betas), weight_decay=args.wd)
    def lr_factor(s: int) -> float:
        if args.lr_schedule == "cosine" and s >= args.warmup:
            # LeRobot's cosine_decay_with_warmup (peak lr → lr × --lr-final-ratio over --steps, from step 0).
            cos = 0.5 * (1 + math.cos(math.pi * s / args.steps))
            return args.lr_final_ratio + (1 - args.lr_final_ratio) * cos
        return min(1.0, (s + 1) / max(1, args.warmup))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_factor)
    adv_steps = args.adversarial_steps or (args.steps - args.adversarial_delay)
    print(f"params LAM {sum(q.numel() for q in lam.parameters()) / 1e3:.0f}k WM {sum(q.numel() for q in wm.parameters()) / 1e3:.0f}k; "
          f"{vars(args)}", flush=True)  # fmt: skip

    fixed = torch.randperm(len(train), generator=torch.Generator().manual_seed(2))[:32]
    # EMA copies of the LAM, read by the probe only (warm-up min(d, (1 + s) / (10 + s)) against the
    # bias of a young average; buffers, i.e. batch_l2's running statistics, are the live LAM's).
    emas = {d: copy.deepcopy(lam).requires_grad_(False) for d in args.ema_decay}

    def update_emas(s: int) -> None:
        for d, ema in emas.items():
            rate = 1.0 - min(d, (1 + s) / (10 + s))
            with torch.no_grad():
                for q_ema, q in zip(ema.parameters(), lam.parameters()):
                    q_ema.lerp_(q, rate)
                for b_ema, b in zip(ema.buffers(), lam.buffers()):
                    b_ema.copy_(b)

    def report(step: int, logs: str) -> None:
        nonlocal batch_idx
        m = probe.measure(lam)
        meter = deterministic_meter if args.deterministic else x0_meter
        if args.oracle_z:  # the oracle exists for training clips only
            batch_idx = fixed
            extra = " | train-clip x0 PSNR true/shuf {:.2f}/{:.2f}".format(*meter(model, train[fixed]))
        elif args.deterministic:
            extra = " | decoder PSNR true/shuf {:.2f}/{:.2f}".format(*meter(model, held))
        else:
            extra = "" if args.supervised else " | x0 PSNR true/shuf@0.5 {:.2f}/{:.2f}".format(*x0_meter(model, held))
        print(f"step {step:5d} {time.perf_counter() - start:5.0f}s {logs}| R² {fmt(m['action'])} | leak R² "
              f"{fmt(m['leak'])} | kNN R² {fmt(m['knn'])} | erank {float(m['erank']):.2f}{extra}", flush=True)  # fmt: skip
        for d, ema in emas.items():
            me = probe.measure(ema)
            print(f"           EMA {d:g} | R² {fmt(me['action'])} | leak R² {fmt(me['leak'])} | "
                  f"erank {float(me['erank']):.2f}", flush=True)

    batch_idx = torch.zeros(0, dtype=torch.long)
    if args.oracle_z:
        pad = torch.zeros(args.latent_dim - 5)

        def oracle_encode(frames: torch.Tensor) -> torch.Tensor:
            if len(frames) != len(batch_idx):  # meters on held-out clips: no true actions there
                return F.normalize(torch.ones(*frames.shape[:1], frames.shape[1] - 1, args.latent_dim), dim=-1)
            a = targets[batch_idx].clone()  # (B, c, 4)
            a[..., args.oracle_drop] = 0.0
            ones = torch.ones(*a.shape[:2], 1)
            return F.normalize(torch.cat([2.0 * a, ones, pad.expand(*a.shape[:2], -1)], dim=-1), dim=-1)

        model.encode = oracle_encode
    gen = torch.Generator().manual_seed(args.seed)
    start = time.perf_counter()
    acc, n = {}, 0
    report(0, "")
    def batches():
        """Clip indices per step: draws with replacement, or lerobot-train's way, a fresh permutation
        per pass over the clips (a pass's last partial batch is dropped)."""
        while True:
            if args.sampling == "replacement":
                yield torch.randint(len(train), (args.batch,), generator=gen)
            else:
                yield from torch.randperm(len(train), generator=gen).split(args.batch)[: len(train) // args.batch]

    for step, idx in zip(range(1, args.steps + 1), batches()):
        current_step = step
        if args.oracle_z:
            batch_idx = idx
        if args.supervised:
            z = model.encode(train[idx])
            loss = F.mse_loss(head(z), targets[idx])
            out = {"loss": loss}
        elif args.deterministic:
            out = deterministic_loss(model, train[idx])
        else:
            delay = args.adversarial_delay
            delta = 0.0 if args.no_adversarial or step <= delay else adversarial_weight(step - 1 - delay, adv_steps)
            delta *= args.delta_max
            out = model.training_loss(train[idx], delta, adversarial=not args.no_adversarial)
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        torch.nn.utils.clip_grad_norm_([q for g in opt.param_groups for q in g["params"]], args.clip_grad)
        opt.step()
        sched.step()
        update_emas(step)
        for k in ("loss", "loss_cond", "loss_zonly"):
            if k in out:
                acc[k] = acc.get(k, 0.0) + float(out[k].detach())
        n += 1
        if step % args.eval_every == 0 or step == args.steps:
            report(step, " ".join(f"{k} {v / n:.4f}" for k, v in acc.items()) + " ")
            acc, n = {}, 0
    train_s = time.perf_counter() - start
    sampled = not (args.supervised or args.oracle_z or args.deterministic)
    if sampled:
        meters = compute_meters(model, held, args.ode_steps)
        print(f"PF-ODE meters ({args.ode_steps} steps): " + ", ".join(f"{k} {v:.3f}" for k, v in meters.items()))
    m = probe.measure(lam)
    print(f"RESULT train {train_s:.0f}s | R² xyz {fmt(m['action'])} | pixel anchor {fmt(probe.pixel)} | leak R² "
          f"{fmt(m['leak'])} (pixel {fmt(probe.pixel_leak)}) | kNN R² {fmt(m['knn'])} (pixel {fmt(probe.pixel_knn)}) "
          f"| erank {float(m['erank']):.2f}"
          + (f" | ΔPSNR {meters['delta_psnr']:.2f} leakage {meters['leakage_psnr']:.2f}" if sampled else ""), flush=True)  # fmt: skip
    for d, ema in emas.items():
        me = probe.measure(ema)
        print(f"RESULT EMA {d:g} | R² xyz {fmt(me['action'])} | leak R² {fmt(me['leak'])} | kNN R² {fmt(me['knn'])} "
              f"| erank {float(me['erank']):.2f}", flush=True)
    if probe_dec is not None:
        md = probe_dec.measure(lam)
        print(f"RESULT decoded probe | R² xyz {fmt(md['action'])} | pixel anchor {fmt(probe_dec.pixel)} | leak R² "
              f"{fmt(md['leak'])} | erank {float(md['erank']):.2f}", flush=True)
    if args.probe_folds:
        for name, pr in (("rendered", probe), ("decoded", probe_dec)):
            if pr is None:
                continue
            cv = pr.cv_r2(pr.latents(lam), ("action", "ee_next"), args.probe_folds)
            (a_z, a_px), (l_z, l_px) = cv["action"], cv["ee_next"]
            print(f"RESULT {args.probe_folds}-fold {name} probe | R² xyz {fmt(a_z, 3)} | pixel anchor {fmt(a_px, 3)} | "
                  f"leak R² {fmt(l_z, 3)} (pixel {fmt(l_px, 3)})", flush=True)


if __name__ == "__main__":
    main()
