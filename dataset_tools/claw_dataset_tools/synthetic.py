"""Built-in generated video datasets: the README job's default data and the tests' fixtures.

A "block world": a coloured agent square moves with a hidden, piecewise-constant velocity (the true
action) over a textured background with static distractor squares whose colours change per episode.
The only thing that differs between consecutive frames is the agent's motion, so a latent action
model that works must recover the velocity, and one that leaks can be caught (the distractors make
"encode the next frame" a worse strategy than "encode the motion").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

CAMERA_KEY = "observation.images.front"


@dataclass
class BlockWorldEpisode:
    frames: np.ndarray  # (T, H, W, 3) uint8
    states: np.ndarray  # (T, 2) float32, agent centre in [0, 1]
    actions: np.ndarray  # (T, 2) float32, velocity applied after frame t, in [-1, 1]


def render_block_world(
    rng: np.random.Generator, length: int, size: int = 64, hold: int = 4, speed: float | None = None
) -> BlockWorldEpisode:
    """Renders one episode; the velocity is resampled every `hold` steps."""
    speed = size / 16 if speed is None else speed
    agent = max(4, size // 8)
    background = (rng.integers(40, 90) + rng.integers(0, 25, size=(size, size, 1))).astype(np.uint8)
    background = np.repeat(background, 3, axis=2)
    canvas = background.copy()
    for _ in range(3):
        s = int(rng.integers(agent // 2, agent + 2))
        y, x = rng.integers(0, size - s, size=2)
        canvas[y : y + s, x : x + s] = rng.integers(0, 256, size=3)
    colour = rng.integers(150, 256, size=3)
    pos = rng.uniform(agent, size - 2 * agent, size=2)
    frames, states, actions = [], [], []
    action = np.zeros(2)
    for t in range(length):
        if t % hold == 0:
            action = rng.uniform(-1.0, 1.0, size=2)
        frame = canvas.copy()
        y, x = np.round(pos).astype(int)
        frame[y : y + agent, x : x + agent] = colour
        frames.append(frame)
        states.append((pos + agent / 2) / size)
        actions.append(action.copy())
        new_pos = pos + speed * action
        # Bounce off the walls so the agent never leaves the image.
        for i in range(2):
            if not 0 <= new_pos[i] <= size - agent:
                action[i] = -action[i]
                actions[-1][i] = action[i]
                new_pos[i] = pos[i] + speed * action[i]
        pos = np.clip(new_pos, 0, size - agent)
    return BlockWorldEpisode(
        np.stack(frames).astype(np.uint8),
        np.stack(states).astype(np.float32),
        np.stack(actions).astype(np.float32),
    )


def make_synthetic_dataset(
    root: str | Path,
    repo_id: str = "local/claw_block_world",
    num_episodes: int = 8,
    episode_length: int = 40,
    image_size: int = 64,
    fps: int = 10,
    with_state: bool = False,
    with_actions: bool = False,
    seed: int = 0,
    camera_key: str = CAMERA_KEY,
    task: str = "move the block",
):
    """Writes a LeRobotDataset v3 of block-world episodes at `root` (which must not exist yet).

    Without `with_actions` the dataset is action-free, the input `claw` trains on. Returns the
    `LeRobotDataset`.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {camera_key: {"dtype": "video", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"]}}
    if with_state:
        features["observation.state"] = {"dtype": "float32", "shape": (2,), "names": ["x", "y"]}
    if with_actions:
        features["action"] = {"dtype": "float32", "shape": (2,), "names": ["vx", "vy"]}
    dataset = LeRobotDataset.create(
        repo_id=repo_id, fps=fps, features=features, root=Path(root), robot_type="block_world", use_videos=True
    )
    rng = np.random.default_rng(seed)
    for _ in range(num_episodes):
        episode = render_block_world(rng, episode_length, image_size)
        for t in range(episode_length):
            frame = {camera_key: episode.frames[t], "task": task}
            if with_state:
                frame["observation.state"] = episode.states[t]
            if with_actions:
                frame["action"] = episode.actions[t]
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return dataset
