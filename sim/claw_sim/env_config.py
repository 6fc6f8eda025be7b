"""`--env.type=claw_ur5`: the LeRobot EnvConfig of the simulated tabletop, and its gymnasium ids.

Imported by every lerobot CLI at start-up (through the plugin's __init__), so it must stay light:
no mujoco, no ogbench; gymnasium gets string entry points only.

    lerobot-eval --policy.path=CKPT --env.type=claw_ur5 --env.task=push_duck --eval.n_episodes=10

In eval_info.json, `avg_sum_reward` is the paper's mean progress score (each reached stage pays a
reward of 1 once), and `pc_success` the share of episodes with every stage reached.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from gymnasium.envs.registration import registry
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from claw_sim.tasks import GYM_IDS, LAYOUTS, TASKS

CAMERA_KEY = "observation.images.front"

for _task, _gym_id in GYM_IDS.items():
    if _gym_id not in registry:
        gym.register(
            id=_gym_id,
            entry_point="claw_sim.env:ClawTabletopEnv",
            max_episode_steps=TASKS[_task].max_episode_steps,
            kwargs={"task": _task},
        )


@EnvConfig.register_subclass("claw_ur5")
@dataclass
class ClawUR5EnvConfig(EnvConfig):
    """The UR5e duck tabletop; `task` is push_duck | cover_duck | push_and_cover_duck."""

    task: str | None = "push_duck"
    fps: int = 10
    episode_length: int | None = None  # None: the task's default (150 / 150 / 300 steps)
    image_size: int = 64
    embodiment: str = "ur5e"  # or "hand" (the floating second embodiment)
    layout: str = "wide"  # wide | table: the family of initial layouts (claw_sim.tasks.LAYOUTS)
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            "action": "action",
            "agent_pos": "observation.state",
            "pixels/front": CAMERA_KEY,
        }
    )

    def __post_init__(self):
        if self.task not in TASKS:
            raise ValueError(f"--env.task={self.task!r} is not a claw_ur5 task; choose one of {sorted(TASKS)}")
        if self.embodiment not in ("ur5e", "hand"):
            raise ValueError(f"--env.embodiment={self.embodiment!r}: choose ur5e or hand")
        if self.layout not in LAYOUTS:
            raise ValueError(f"--env.layout={self.layout!r}: choose one of {list(LAYOUTS)}")
        if self.fps != 10:
            raise ValueError(f"--env.fps={self.fps}: the simulator's control rate is fixed at 10 Hz")
        size = (self.image_size, self.image_size, 3)
        self.features = {
            "action": PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(7 if self.embodiment == "ur5e" else 4,)),
            "pixels/front": PolicyFeature(type=FeatureType.VISUAL, shape=size),
        }

    @property
    def package_name(self) -> str:
        return "claw_sim.env_config"

    @property
    def gym_id(self) -> str:
        return GYM_IDS[self.task]

    @property
    def gym_kwargs(self) -> dict:
        return {
            "image_size": self.image_size,
            "embodiment": self.embodiment,
            "layout": self.layout,
            "max_episode_steps": self.episode_length or TASKS[self.task].max_episode_steps,
        }
