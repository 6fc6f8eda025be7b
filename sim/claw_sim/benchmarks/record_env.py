"""`claw-record-env`: video from benchmarks written by others (Crafter, Procgen, OGBench Scene) as LeRobotDatasets.

    claw-record-env --env=crafter --episodes=100 --repo_id=local/crafter --root=data/crafter
    claw-record-env --env=crafter --mode=lookup --episodes=20 --seed=100000 --repo_id=local/crafter_lookup --root=data/crafter_lookup
    claw-record-env --env=procgen_ninja --episodes=500 --repo_id=local/ninja --root=data/ninja
    claw-record-env --env=ogbench_scene --render=fast --episodes=50 --repo_id=local/scene --root=data/scene

`--mode=train` (default) writes `observation.images.front` only: action-free video for training
a latent action model. `--mode=lookup` adds the true `action` (the benchmark's own action: Crafter's
and Procgen's action index as int64 (1,), OGBench's 5-d float32), for lookup sets and evaluation.
Episode `i` is played from seed `--seed + i`; every episode (seed, steps, the env's statistics)
is listed in `<root>/meta/claw_record_env.json`.

Resuming and writing are claw-sim-record's (`claw_sim.resumable`): the same part datasets under
`<root>.parts/`, each a LeRobotDataset finalized and marked before the next starts, then merged with
LeRobot's `aggregate_datasets`. Rerunning an interrupted command keeps the finished parts, drops an
unfinished one and goes on from its first seed; a rerun on a complete dataset is a no-op (one killed
while the parts were being deleted just finishes deleting them).
"""

# No `from __future__ import annotations`: lerobot.configs.parser reads the real annotation of `_main`.

import logging
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from lerobot.configs import parser
from tqdm import tqdm

from claw_sim import resumable
from claw_sim.benchmarks import ENVS, make_recorder
from claw_sim.record import CAMERA_KEY

MARKER = "claw_record_env.json"
MODES = ("train", "lookup")


@dataclass
class RecordEnvConfig:
    env: str | None = None  # crafter | procgen_climber | procgen_jumper | procgen_ninja | ogbench_scene (required)
    mode: str = "train"  # train: image-only | lookup: also the true `action`
    episodes: int = 10
    repo_id: str = "local/claw_record_env"
    root: Path | None = None  # the dataset folder to create (required)
    seed: int = 0  # episode i uses seed + i
    max_steps: int | None = None  # frames per episode at most; None: the env's (crafter 500, procgen 1000, ogbench 1001)
    task: str | None = None  # crafter: greedy_wood | single_wood; ogbench_scene: any | open_drawer | close_drawer | push_button
    render: str | None = None  # ogbench_scene: default | fast | flat (see docs/reference/claw-record-env.md)
    part_size: int = 10  # episodes per resumable part

    def validate(self) -> None:
        if self.env is None:
            raise ValueError(f"--env is required: one of {sorted(ENVS)}")
        if self.env not in ENVS:
            raise ValueError(f"--env={self.env!r} is not a known benchmark; choose one of {sorted(ENVS)}")
        if self.root is None:
            raise ValueError("--root is required: the folder the dataset is written to (it must not exist yet)")
        if self.mode not in MODES:
            raise ValueError(f"--mode={self.mode!r}: choose train (image-only) or lookup (with the true action)")
        for name in ("episodes", "part_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name}={getattr(self, name)} must be at least 1")
        if self.max_steps is not None and self.max_steps < 2:
            raise ValueError(f"--max_steps={self.max_steps} must be at least 2")


def dataset_features(recorder, mode: str) -> dict:
    features = {CAMERA_KEY: {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]}}
    if mode == "lookup":
        features["action"] = dict(recorder.action_feature)
    return features


def record(cfg: RecordEnvConfig) -> dict:
    """Records (or resumes) the dataset `cfg` describes; returns the summary written to the marker file."""
    cfg.validate()
    root = Path(cfg.root)
    summary = resumable.complete_summary(root, MARKER, cfg.episodes, "claw-record-env")
    if summary is not None:
        return summary

    recorder = make_recorder(cfg.env, task=cfg.task, render=cfg.render)
    from claw_sim.writer import add_frames, create_dataset  # LeRobot's writer, offline options

    parts, finished = resumable.start(root, MARKER)
    episodes = [ep for _, rec in finished for ep in rec["episodes"]]
    max_steps = cfg.max_steps or recorder.default_max_steps
    features = dataset_features(recorder, cfg.mode)
    robot_type = f"claw_{cfg.env}"

    bar = tqdm(total=cfg.episodes, initial=len(episodes), desc=f"{cfg.env} {cfg.mode}", unit="ep")
    frames_done, t0 = 0, time.perf_counter()
    try:
        while len(episodes) < cfg.episodes:
            index = len(finished)
            tmp = resumable.part_root(parts, index)
            ds = create_dataset(
                cfg.repo_id, fps=recorder.fps, features=features, root=tmp, robot_type=robot_type
            )
            part_eps = []
            while len(part_eps) < cfg.part_size and len(episodes) + len(part_eps) < cfg.episodes:
                seed = cfg.seed + len(episodes) + len(part_eps)
                frames = []

                def keep(image, action):
                    frame = {CAMERA_KEY: image}
                    if cfg.mode == "lookup":
                        frame["action"] = action
                    frames.append(frame)  # noqa: B023  (called within this iteration)

                result = recorder.episode(seed, max_steps, keep)
                add_frames(ds, ({**frame, "task": result["task"]} for frame in frames))
                ds.save_episode()
                part_eps.append({"seed": seed, **result})
                frames_done += len(frames)
                bar.update(1)
                bar.set_postfix(frames=frames_done, fps=f"{frames_done / (time.perf_counter() - t0):.1f}")
            ds.finalize()
            rec = {"episodes": part_eps}
            finished.append((resumable.finish_part(tmp, MARKER, rec), rec))
            episodes += part_eps
    finally:
        bar.close()
        recorder.close()

    summary = {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "max_steps": max_steps,
        "fps": recorder.fps,
        "action_meanings": recorder.action_meanings,
        "episodes": [{"episode_index": i, **ep} for i, ep in enumerate(episodes)],
    }
    resumable.aggregate(root, cfg.repo_id, [p for p, _ in finished], MARKER, summary)
    line = f"wrote {len(episodes)} episodes ({sum(ep['steps'] for ep in episodes)} frames) of {cfg.env} to {root}"
    if all("success" in ep for ep in episodes):
        line += f"; successful episodes: {sum(bool(ep['success']) for ep in episodes)}/{len(episodes)}"
    print(line)
    return summary


@parser.wrap()
def _main(cfg: RecordEnvConfig) -> int:
    return resumable.run_cli("claw-record-env", record, cfg, (*resumable.CLI_ERRORS, ImportError))


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    sys.exit(_main())


if __name__ == "__main__":
    main()
