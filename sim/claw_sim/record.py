"""`claw-sim-record`: scripted demos or task-free play from the simulated tabletop, as a LeRobotDataset.

    claw-sim-record --task=push_duck --episodes=20 --repo_id=local/push_duck --root=data/push_duck
    claw-sim-record --mode=play --embodiment=hand --episodes=50 --repo_id=local/play_hand --root=data/play_hand

Demo mode writes `observation.images.front`, `observation.state` and `action` with the task's
instruction as the task text, keeping only successful demos unless `--keep_failed=true`. Play mode
writes `observation.images.front` only (task text `play <embodiment>`), so arm and hand play share
their features and can be merged. `--record_actions=true` also writes play's `observation.state` and
`action` (the same features as demo mode): held-out play for evaluation, e.g. `claw-diagnose`'s
action probe, or the oracle's targets; to train CLAW on it, remove those columns first
(`lerobot-edit-dataset --operation.type=remove_feature`, as claw-demo does).

Seeds: episode attempts use seeds `--seed`, `--seed`+1, ...; a failed demo's seed is skipped (and
listed). Every kept episode's seed is in `<root>/meta/claw_sim_record.json`, so it can be replayed.

Resuming: episodes are written in part datasets of `--part_size` episodes under `<root>.parts/`,
each finalized before the next starts; a rerun of the same command keeps the finished parts, drops
an unfinished one and goes on from its first seed. When all episodes are in, the parts are
aggregated into `<root>` with LeRobot's `aggregate_datasets` and deleted. The scheme lives in
`claw_sim.resumable`, shared with `claw-record-env`.
"""

# No `from __future__ import annotations`: lerobot.configs.parser reads the real annotation of `_main`.

import logging
import shutil
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from lerobot.configs import parser
from tqdm import tqdm

from claw_sim import resumable
from claw_sim.tasks import LAYOUTS, TASKS

CAMERA_KEY = "observation.images.front"
MARKER = "claw_sim_record.json"
STATE_NAMES = {
    "ur5e": ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper"],
    "hand": ["x", "y", "z", "gripper"],
}
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]


@dataclass
class RecordConfig:
    task: str = "push_duck"  # push_duck | cover_duck | push_and_cover_duck (play: sets the initial layouts)
    mode: str = "demo"  # demo | play
    embodiment: str = "ur5e"  # ur5e | hand
    episodes: int = 20
    repo_id: str = "local/claw_sim"
    root: Path | None = None  # the dataset folder to create (required)
    seed: int = 0  # first seed
    image_size: int = 64
    play_steps: int = 200  # frames per play episode (20 s at 10 Hz)
    max_steps: int | None = None  # demo step limit; None: the task's (150 / 150 / 300)
    keep_failed: bool = False  # demo mode: also keep demos that did not reach every stage
    max_attempts: int | None = None  # demo mode: give up after this many seeds; None: 3 x episodes
    part_size: int = 10  # episodes per resumable part
    record_actions: bool = False  # play mode: also write observation.state and action (for evaluation only)
    layout: str = "wide"  # wide | table: the family of initial layouts (claw_sim.tasks.LAYOUTS)

    def validate(self) -> None:
        if self.root is None:
            raise ValueError("--root is required: the folder the dataset is written to (it must not exist yet)")
        if self.task not in TASKS:
            raise ValueError(f"--task={self.task!r}: choose one of {sorted(TASKS)}")
        if self.mode not in ("demo", "play"):
            raise ValueError(f"--mode={self.mode!r}: choose demo or play")
        if self.embodiment not in STATE_NAMES:
            raise ValueError(f"--embodiment={self.embodiment!r}: choose one of {sorted(STATE_NAMES)}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"--layout={self.layout!r}: choose one of {list(LAYOUTS)}")
        if self.record_actions and self.mode != "play":
            raise ValueError("--record_actions=true is a play-mode flag (demo mode always writes the actions); add --mode=play")
        for name in ("episodes", "image_size", "play_steps", "part_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name}={getattr(self, name)} must be at least 1")


def dataset_features(cfg: RecordConfig) -> dict:
    size = (cfg.image_size, cfg.image_size, 3)
    features = {CAMERA_KEY: {"dtype": "video", "shape": size, "names": ["height", "width", "channels"]}}
    if cfg.mode == "demo" or cfg.record_actions:
        names = STATE_NAMES[cfg.embodiment]
        features["observation.state"] = {"dtype": "float32", "shape": (len(names),), "names": names}
        features["action"] = {"dtype": "float32", "shape": (4,), "names": ACTION_NAMES}
    return features


def task_text(cfg: RecordConfig) -> str:
    return TASKS[cfg.task].instruction if cfg.mode == "demo" else f"play {cfg.embodiment}"


def robot_type(cfg: RecordConfig) -> str:
    # One robot_type for all play: LeRobot's aggregate_datasets merges only equal robot types, and the
    # embodiment is already in the task text.
    return cfg.embodiment if cfg.mode == "demo" else "claw_sim_play"


def _record_episode(env, cfg: RecordConfig, seed: int) -> tuple[dict, list[dict]]:
    from claw_sim.teleop import run_episode, run_play

    frames: list[dict] = []
    with_actions = cfg.mode == "demo" or cfg.record_actions

    def keep(obs, action):
        # `obs` is the observation the action was chosen from; the action moves it to the next frame.
        frame = {CAMERA_KEY: obs["pixels"]["front"]}
        if with_actions:
            frame.update({"observation.state": obs["agent_pos"], "action": np.asarray(action, np.float32)})
        frames.append(frame)

    if cfg.mode == "demo":
        result = run_episode(env, seed, max_steps=cfg.max_steps, on_step=keep)
    else:
        result = run_play(env, seed, cfg.play_steps, on_step=keep)
        result.update(score=0, success=True)
    return result, frames


def record(cfg: RecordConfig) -> dict:
    """Records (or resumes) the dataset `cfg` describes; returns the summary written to the marker file."""
    cfg.validate()
    from claw_sim.env import ClawTabletopEnv
    from claw_sim.writer import add_frames, create_dataset  # LeRobot's writer, offline options

    root = Path(cfg.root)
    summary = resumable.complete_summary(root, MARKER, cfg.episodes, "claw-sim-record")
    if summary is not None:
        return summary
    parts, finished = resumable.start(root, MARKER)
    episodes = [ep for _, rec in finished for ep in rec["episodes"]]
    skipped = [s for _, rec in finished for s in rec["skipped_seeds"]]
    next_seed = max([rec["next_seed"] for _, rec in finished], default=cfg.seed)
    max_attempts = cfg.max_attempts or 3 * cfg.episodes
    text = task_text(cfg)

    env = ClawTabletopEnv(cfg.task, image_size=cfg.image_size, embodiment=cfg.embodiment, layout=cfg.layout)
    bar = tqdm(total=cfg.episodes, initial=len(episodes), desc=f"{cfg.mode} {cfg.task} ({cfg.embodiment})", unit="ep")
    try:
        while len(episodes) < cfg.episodes:
            if next_seed - cfg.seed >= max_attempts:
                raise RuntimeError(
                    f"only {len(episodes)} of {cfg.episodes} demos succeeded in {max_attempts} seeds; "
                    "raise --max_attempts or pass --keep_failed=true"
                )
            index = len(finished)
            tmp = resumable.part_root(parts, index)
            ds = create_dataset(
                cfg.repo_id, fps=10, features=dataset_features(cfg), root=tmp, robot_type=robot_type(cfg)
            )
            part_eps, part_skipped = [], []
            while len(part_eps) < cfg.part_size and len(episodes) + len(part_eps) < cfg.episodes:
                if next_seed - cfg.seed >= max_attempts:
                    break
                result, frames = _record_episode(env, cfg, next_seed)
                next_seed += 1
                if not (result["success"] or cfg.keep_failed):
                    part_skipped.append(result["seed"])
                    bar.set_postfix(skipped=len(skipped) + len(part_skipped))
                    continue
                add_frames(ds, ({**frame, "task": text} for frame in frames))
                ds.save_episode()
                part_eps.append(result)
                bar.update(1)
            if not part_eps:
                shutil.rmtree(tmp)
                skipped += part_skipped
                continue
            ds.finalize()
            part_record = {"episodes": part_eps, "skipped_seeds": part_skipped, "next_seed": next_seed}
            finished.append((resumable.finish_part(tmp, MARKER, part_record), part_record))
            episodes += part_eps
            skipped += part_skipped
    finally:
        bar.close()
        env.close()

    summary = {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "task_text": text,
        "episodes": [{"episode_index": i, **ep} for i, ep in enumerate(episodes)],
        "skipped_seeds": skipped,
        "attempts": len(episodes) + len(skipped),
    }
    resumable.aggregate(root, cfg.repo_id, [p for p, _ in finished], MARKER, summary)
    print(
        f"wrote {len(episodes)} episodes ({sum(ep['steps'] for ep in episodes)} frames) to {root}; "
        f"skipped seeds (failed demos): {skipped or 'none'}"
    )
    return summary


@parser.wrap()
def _main(cfg: RecordConfig) -> int:
    return resumable.run_cli("claw-sim-record", record, cfg)


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    sys.exit(_main())


if __name__ == "__main__":
    main()
