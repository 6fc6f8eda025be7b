"""Procgen Climber / Jumper / Ninja (procgen-mirror 0.10.7) with AdaWorld's biased random actions.

The paper follows AdaWorld: one video per random scene, a random action every step, ending after
1,000 steps or when the game says done, but with a *biased schedule* instead of uniform sampling:
for a short window one action is favoured, then another. Neither paper gives the numbers; ours:

- the window lasts a uniform 8-24 steps (0.5-1.6 s at Procgen's 15 fps);
- in a window the favoured action (uniform over the 15 buttons) is taken with probability 0.5,
  otherwise a uniform action over all 15 (so the favoured one has 0.53 in total);
- each episode is its own level: `num_levels=1, start_level=seed, rand_seed=seed`, as AdaWorld's
  released `sample_procgen.py` does (one level per video), `distribution_mode="hard"` (AdaWorld's).

Frames are the 64 x 64 observation the agent sees (`observe()`'s `rgb`), the one before each action.
"""

import numpy as np

# procgen's 15 button combos (ProcgenGym3Env.get_combos()), in action-index order
ACTIONS = [
    "left+down", "left", "left+up", "down", "noop", "up", "right+down", "right", "right+up",
    "d", "a", "w", "s", "q", "e",
]
WINDOW = (8, 24)
FAVOURED_P = 0.5


class BiasedRandomActions:
    """AdaWorld-style biased schedule (see the module docstring), seeded."""

    def __init__(self, seed: int, num_actions: int = 15, window=WINDOW, favoured_p: float = FAVOURED_P):
        self.rng = np.random.default_rng(seed)
        self.n = num_actions
        self.window = window
        self.favoured_p = favoured_p
        self.favoured, self.left = 0, 0

    def __call__(self) -> int:
        if self.left <= 0:
            self.favoured = int(self.rng.integers(self.n))
            self.left = int(self.rng.integers(self.window[0], self.window[1] + 1))
        self.left -= 1
        if self.rng.random() < self.favoured_p:
            return self.favoured
        return int(self.rng.integers(self.n))


class ProcgenRecorder:
    """`--env=procgen_<game>`: biased random play, 64 x 64, 15 fps, action = the button index."""

    fps = 15
    tasks = ("random",)
    default_max_steps = 1000
    action_feature = {"dtype": "int64", "shape": (1,), "names": ["procgen_action"]}
    action_meanings = ACTIONS

    def __init__(self, name: str, task: str | None = None, render: str | None = None, distribution_mode: str = "hard"):
        self.name = name
        self.game = name.removeprefix("procgen_")
        if task not in (None, "random"):
            raise ValueError(f"--task={task!r} for {name}: Procgen has one recorder task, random")
        if render not in (None, "default"):
            raise ValueError("--render is an ogbench_scene flag; Procgen has one renderer")
        self.distribution_mode = distribution_mode
        from procgen import ProcgenGym3Env  # noqa: F401  (fail early with a clear import error)

    def make_env(self, seed: int):
        """The one-level gym3 env of `seed` the recorder plays; a fresh one per seed replays it exactly."""
        from procgen import ProcgenGym3Env

        return ProcgenGym3Env(
            num=1, env_name=self.game, distribution_mode=self.distribution_mode,
            num_levels=1, start_level=seed, rand_seed=seed,
        )

    def episode(self, seed: int, max_steps: int, on_frame) -> dict:
        env = self.make_env(seed)
        policy = BiasedRandomActions(seed)
        _, obs, _ = env.observe()
        steps, ret, done = 0, 0.0, False
        while steps < max_steps:
            action = policy()
            on_frame(np.ascontiguousarray(obs["rgb"][0]), np.array([action], np.int64))
            env.act(np.array([action], np.int32))
            rew, obs, first = env.observe()
            steps += 1
            ret += float(rew[0])
            if first[0]:  # the game ended (done) and auto-reset: the new level's first frame is not ours
                done = True
                break
        if hasattr(env, "close"):
            env.close()
        return {"task": f"play {self.game}", "steps": steps, "return": ret, "done": done}

    def close(self) -> None:
        pass
