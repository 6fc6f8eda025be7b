"""claw_act vs LeRobot `act`: train-step and select_action latency on the same batches and weights.

Both policies get the same config values, the same initial weights (claw_act keeps ACT's parameter
names) and the same inputs; the timed calls alternate A/B so machine load hits both alike. Printed
ratios are claw_act ÷ act medians (target ≤ 1.05). On a CPU the default clock is the calling
thread's CPU time with one torch thread (`--threads 1`): on a shared machine wall time swings by
10x with other tenants' load, CPU time of a single-threaded op does not. On CUDA it is wall time
with synchronisation. Rows:
  pretrain  claw_act stage=pretrain (unit-sphere head, image-only) vs act on 32-d latent targets
  scratch   claw_act stage=scratch vs act on 2-d robot actions with robot state (identical nets)
  finetune  claw_act stage=finetune (frozen ResNet) vs act: informative, the frozen encoder is the point
With `--baseline channels_first` the timed policy is claw_act with `channels_last=true` and the
reference the same claw_act with ACT's layout (the default; same weights), so the ratio is what
the channels-last backbone input buys; `--preset cpu` is claw-demo's
cpu-preset ACT (width 128, ResNet cut after layer2, frames resized to 32 px; claw_act only, so only
with that baseline).

    .venv/bin/python bench/bench_claw_act.py [--iters 30] [--batch_size 4] [--preset small|medium|act|cpu] [--threads 1]
    .venv/bin/python bench/bench_claw_act.py --preset cpu --batch_size 16 --baseline channels_first
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy

import lerobot_policy_claw  # noqa: F401
from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig
from lerobot_policy_claw.claw_act.modeling_claw_act import ClawActPolicy

CAMERA = "observation.images.front"
PRESETS = {
    # A mid-sized ACT that fits a CPU benchmark; same ResNet-18 backbone as the default.
    "medium": dict(
        dim_model=256,
        n_heads=8,
        dim_feedforward=1024,
        n_encoder_layers=2,
        n_decoder_layers=1,
        n_vae_encoder_layers=2,
        chunk_size=20,
        n_action_steps=20,
    ),
    # The tests' dims with the full ResNet-18: the ResNet dominates, as in most ACT deployments.
    "small": dict(
        dim_model=64,
        n_heads=4,
        dim_feedforward=128,
        n_encoder_layers=1,
        n_decoder_layers=1,
        n_vae_encoder_layers=1,
        chunk_size=10,
        n_action_steps=10,
    ),
    "act": dict(),  # LeRobot's ACT defaults (52 M parameters, chunk 100)
}
# claw_pipeline.demo.presets._CPU_ACT, the claw-demo cpu preset's ACT: `small` twice as wide.
PRESETS["cpu"] = {**PRESETS["small"], "dim_model": 128, "dim_feedforward": 512}
# --baseline: (column label, what the reference policy is).
REFERENCES = {
    "act": ("act", "LeRobot act"),
    "channels_first": ("NCHW", "claw_act in ACT's layout; timed: claw_act --policy.channels_last=true"),
}
# Fields LeRobot's ACT does not have, per preset (claw_act only).
CLAW_ONLY = {"cpu": dict(backbone_layer="layer2", backbone_image_size=32)}


def make_configs(stage: str, preset: str, device: str) -> tuple[ACTConfig, ClawActConfig]:
    action_dim = 32 if stage == "pretrain" else 2
    inputs = {CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}
    if stage != "pretrain":
        inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (2,))
    common = dict(
        input_features=inputs,
        output_features={"action": PolicyFeature(FeatureType.ACTION, (action_dim,))},
        pretrained_backbone_weights=None,
        device=device,
        **PRESETS[preset],
    )
    return ACTConfig(**common), ClawActConfig(stage=stage, **common, **CLAW_ONLY.get(preset, {}))


def make_batch(cfg: ACTConfig, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
    action_dim = cfg.action_feature.shape[0]
    batch = {
        CAMERA: torch.rand(batch_size, 3, 64, 64, generator=generator),
        "action": torch.randn(batch_size, cfg.chunk_size, action_dim, generator=generator),
        "action_is_pad": torch.zeros(batch_size, cfg.chunk_size, dtype=torch.bool),
    }
    if action_dim == 32:
        batch["action"] = F.normalize(batch["action"], dim=-1)
    if cfg.robot_state_feature is not None:
        batch["observation.state"] = torch.randn(batch_size, 2, generator=generator)
    return {k: v.to(cfg.device) for k, v in batch.items()}


def build(stage: str, preset: str, device: str, baseline: str = "act"):
    act_cfg, claw_cfg = make_configs(stage, preset, device)
    if stage == "finetune":
        claw_cfg.pretrained_path = "bench"  # weights are copied below instead of loaded
    torch.manual_seed(0)
    if baseline == "channels_first":
        ref = ClawActPolicy(replace(claw_cfg, channels_last=False)).to(device)
        claw_cfg = replace(claw_cfg, channels_last=True)
    elif preset in CLAW_ONLY:
        raise SystemExit(f"--preset {preset} uses claw_act-only fields; run it with --baseline channels_first")
    else:
        ref = ACTPolicy(act_cfg).to(device)
    claw = ClawActPolicy(claw_cfg).to(device)
    claw.load_state_dict(ref.state_dict())  # same names, same start
    return act_cfg, ref, claw


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def act_inputs(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """ACT 0.6.1 needs `observation.state` even image-only; claw_act adds it itself (and is timed doing so)."""
    if "observation.state" in batch:
        return batch
    ref = batch[CAMERA]
    return {**batch, "observation.state": ref.new_zeros(ref.shape[0], 0)}


CLOCK = time.perf_counter


def time_train(policies, batches, iters: int, device: str) -> list[list[float]]:
    optims = [torch.optim.AdamW(p.get_optim_params(), lr=1e-4) for p in policies]
    times: list[list[float]] = [[] for _ in policies]
    for i in range(iters + 3):
        for j, (policy, optim, batch) in enumerate(zip(policies, optims, batches, strict=True)):
            policy.train()
            sync(device)
            t0 = CLOCK()
            loss, _ = policy.forward(batch)
            loss.backward()
            optim.step()
            optim.zero_grad(set_to_none=True)
            sync(device)
            if i >= 3:  # warm-up
                times[j].append(CLOCK() - t0)
    return times


def time_select(policies, observations, iters: int, device: str) -> list[list[float]]:
    times: list[list[float]] = [[] for _ in policies]
    for i in range(iters + 3):
        for j, (policy, obs) in enumerate(zip(policies, observations, strict=True)):
            policy.reset()  # empty queue: every call runs the network
            sync(device)
            t0 = CLOCK()
            policy.select_action(obs)
            sync(device)
            if i >= 3:
                times[j].append(CLOCK() - t0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--iters", type=int, default=30)
    parser.add_argument("--batch_size", type=int, default=4)
    parser.add_argument("--preset", choices=sorted(PRESETS), default="small")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--stages", default="pretrain,scratch,finetune")
    parser.add_argument("--baseline", choices=sorted(REFERENCES), default="act",
                        help="the reference policy: LeRobot's act, or claw_act with channels_last=false")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads on CPU; 1 = time by thread CPU time"
    )
    args = parser.parse_args()
    global CLOCK
    if not args.device.startswith("cuda"):
        torch.set_num_threads(args.threads)
        if args.threads == 1:
            CLOCK = time.thread_time

    print(
        f"device={args.device} threads={torch.get_num_threads()} clock={CLOCK.__name__} preset={args.preset} batch={args.batch_size} iters={args.iters}"
    )
    ref, described = REFERENCES[args.baseline]
    print(f"reference: {described}")
    print(
        f"{'stage':9s} {ref + ' train ms':>12s} {'claw_act ms':>11s} {'ratio':>6s} | {ref + ' select ms':>13s} {'claw_act ms':>11s} {'ratio':>6s}"
    )
    generator = torch.Generator().manual_seed(0)
    for stage in args.stages.split(","):
        cfg, reference, claw = build(stage, args.preset, args.device, args.baseline)
        batch = make_batch(cfg, args.batch_size, generator)
        obs = {k: v[:1] for k, v in batch.items() if k.startswith("observation.")}
        pair = [reference, claw]
        train = [
            statistics.median(t) * 1e3
            for t in time_train(pair, [act_inputs(batch), batch], args.iters, args.device)
        ]
        select = [
            statistics.median(t) * 1e3
            for t in time_select(pair, [act_inputs(obs), obs], args.iters, args.device)
        ]
        print(
            f"{stage:9s} {train[0]:12.1f} {train[1]:11.1f} {train[1] / train[0]:6.3f} | "
            f"{select[0]:13.2f} {select[1]:11.2f} {select[1] / select[0]:6.3f}"
        )


if __name__ == "__main__":
    main()
