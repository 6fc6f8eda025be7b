"""Regenerates the images of docs/reference/sim.md: `MUJOCO_GL=egl python -m claw_sim.figures docs/images`."""

import sys
from pathlib import Path

import numpy as np
from PIL import Image

from claw_sim.env import ClawTabletopEnv
from claw_sim.tasks import TASKS
from claw_sim.teleop import run_episode


def _save(frame: np.ndarray, path: Path) -> None:
    Image.fromarray(frame).save(path)
    print(path)


def _strip(frames: list[np.ndarray], count: int) -> np.ndarray:
    picks = np.linspace(0, len(frames) - 1, count).round().astype(int)
    return np.concatenate([frames[i] for i in picks], axis=1)


def main(out: str = "docs/images") -> None:
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    for task in TASKS:
        for size in (64, 256):
            env = ClawTabletopEnv(task, image_size=size)
            obs, _ = env.reset(seed=0)
            _save(obs["pixels"]["front"], folder / f"sim_{task}_{size}.png")
            env.close()
        env = ClawTabletopEnv(task, image_size=128)
        frames: list[np.ndarray] = []
        run_episode(env, 0, on_step=lambda obs, _: frames.append(obs["pixels"]["front"]))  # noqa: B023  (called within this iteration)
        frames.append(env.render())
        env.close()
        _save(_strip(frames, 6), folder / f"sim_{task}_demo.png")
    for embodiment in ("ur5e", "hand"):
        env = ClawTabletopEnv("push_and_cover_duck", image_size=256, embodiment=embodiment, wrist_camera=True)
        frames = []
        run_episode(env, 2, on_step=lambda obs, _: frames.append(obs["pixels"]["front"]))  # noqa: B023  (called within this iteration)
        obs, _ = env.reset(seed=2)
        _save(np.concatenate([frames[len(frames) // 2], obs["pixels"]["wrist"]], axis=1), folder / f"sim_{embodiment}_front_wrist.png")
        env.close()
    for fast in (True, False):
        env = ClawTabletopEnv("push_and_cover_duck", image_size=256, fast_visuals=fast)
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs, *_ = env.step(np.array([0.0, 0.0, -1.0, -1.0], np.float32))
        _save(obs["pixels"]["front"], folder / f"sim_visuals_{'fast' if fast else 'default'}.png")
        env.close()


if __name__ == "__main__":
    main(*sys.argv[1:])
