"""Evaluation scoring end to end: LeRobot's own vector env and rollout score exactly what gym.make scores.

Table 3 rests on `lerobot-eval`'s `avg_sum_reward` / `pc_success` for the `claw_ur5` env. Here the
scripted teleoperator plays each seed through `gym.make` (the reference: rewards summed until the
episode terminates or is truncated), and a policy that replays those actions runs through the
machinery `lerobot-eval` uses (`make_env` for `--env.type=claw_ur5`, its env processors,
`eval_policy_all` → `rollout`, two episodes in one vector env). The episode length is set so that
one seed ends early (every stage reached) and the other runs to the limit with part of the stages:
its per-episode sum must stop at the limit, and the early one's must not count the steps its
sub-env is still stepped while the other runs (docs/reference/sim.md: rewards are masked after `done`). The
replay plays each seed's *whole* successful sequence, so a limit that did not reach the env (the
slow seed would then finish) shows as a wrong score. The claw-demo report then reads the same
`eval_info.json` (`read_progress_scores`): it must give these sums, not `max_rewards` or `successes`
(which differ from them on Push-and-Cover).
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.pretrained import PreTrainedPolicy

import lerobot_policy_claw  # noqa: F401  (registers claw_ur5, as the CLIs do)

SEEDS = (1000, 1001)  # lerobot-eval's default --seed, and the next: two episodes of one batch


def teleop_trace(task: str, seed: int, limit: int) -> dict:
    """The scripted teleoperator through gym.make: actions, rewards, and how the episode ended."""
    from claw_sim.tasks import GYM_IDS
    from claw_sim.teleop import ScriptedTeleop

    env = gym.make(GYM_IDS[task], max_episode_steps=limit)
    env.reset(seed=seed)
    operator = ScriptedTeleop(env.unwrapped, seed=seed)
    actions, rewards, info, terminated = [], [], {}, False
    for _ in range(limit):
        action = np.asarray(operator.act(), dtype=np.float32)
        _, reward, terminated, truncated, info = env.step(action)
        actions.append(action)
        rewards.append(float(reward))
        if terminated or truncated:
            break
    env.close()
    success = bool(info["is_success"])
    return {"actions": actions, "rewards": rewards, "success": success, "terminated": terminated}


class ReplayPolicy(PreTrainedPolicy):
    """Replays one recorded action sequence per sub-env of each batch (zeros once a sequence ends).

    A PreTrainedPolicy because `eval_policy` accepts nothing else; it has no parameters and its
    config is only a placeholder (ACT's, never used to build a model).
    """

    config_class = ACTConfig
    name = "teleop_replay"

    def __init__(self, sequences: list[list[np.ndarray]]):
        super().__init__(ACTConfig(device="cpu", pretrained_backbone_weights=None))
        self.sequences, self.step = sequences, 0

    def reset(self) -> None:
        self.step = 0

    def select_action(self, batch: dict, **kwargs) -> torch.Tensor:
        assert batch["observation.state"].shape[0] == len(self.sequences)
        rows = [seq[self.step] if self.step < len(seq) else np.zeros(4, np.float32) for seq in self.sequences]
        self.step += 1
        return torch.from_numpy(np.stack(rows))

    def predict_action_chunk(self, batch: dict, **kwargs) -> torch.Tensor:
        return self.select_action(batch)[:, None]

    def forward(self, batch: dict):
        raise NotImplementedError("a replay is not trained")

    def get_optim_params(self) -> dict:
        return {}


@pytest.mark.slow
@pytest.mark.parametrize("task", ["push_duck", "push_and_cover_duck"])
def test_lerobot_eval_scores_what_gym_make_scores(task, tmp_path):
    from lerobot.envs.factory import make_env, make_env_pre_post_processors
    from lerobot.scripts.lerobot_eval import eval_policy_all

    from claw_sim.env_config import ClawUR5EnvConfig
    from claw_sim.tasks import TASKS

    full = [teleop_trace(task, seed, TASKS[task].max_episode_steps) for seed in SEEDS]
    assert all(t["success"] for t in full), "the teleoperator solves both seeds at the task's own limit"
    # A limit between the two success steps: the faster seed ends early, the other is truncated.
    fast, slow = sorted(range(2), key=lambda i: len(full[i]["actions"]))
    assert len(full[fast]["actions"]) < len(full[slow]["actions"]), "seeds that finish at different steps"
    limit = len(full[slow]["actions"]) - 1
    reference = [teleop_trace(task, seed, limit) for seed in SEEDS]
    assert reference[fast]["terminated"] and reference[fast]["success"]
    assert len(reference[slow]["rewards"]) == limit and not reference[slow]["success"]
    expected = [sum(t["rewards"]) for t in reference]
    max_score = len(TASKS[task].stages)
    assert expected[fast] == max_score and expected[slow] < max_score
    assert all(np.array_equal(a, b) for a, b in zip(full[slow]["actions"], reference[slow]["actions"]))

    env_cfg = ClawUR5EnvConfig(task=task, episode_length=limit)
    envs = make_env(env_cfg, n_envs=2, use_async_envs=False)
    env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=None)
    policy = ReplayPolicy([t["actions"] for t in full])  # past the limit for the slow seed
    try:
        with torch.no_grad():
            info = eval_policy_all(
                envs, policy, env_pre, env_post, lambda x: x, lambda x: x, n_episodes=2, start_seed=SEEDS[0]
            )
    finally:
        for suite in envs.values():
            for vec in suite.values():
                vec.close()
    metrics, overall = info["per_task"][0]["metrics"], info["overall"]
    assert metrics["sum_rewards"] == expected, (metrics, expected)
    assert metrics["successes"] == [t["success"] for t in reference]
    assert overall["n_episodes"] == 2
    assert overall["avg_sum_reward"] == sum(expected) / 2
    assert overall["pc_success"] == 100.0 * sum(metrics["successes"]) / 2 == 50.0  # one of the two finished

    # The report's reading of lerobot-eval's eval_info.json (written as lerobot-eval writes it).
    from claw_pipeline.common.stats import score_summary
    from claw_pipeline.demo.report import read_progress_scores

    (tmp_path / "eval_info.json").write_text(json.dumps(info, indent=2))
    scores = read_progress_scores(tmp_path / "eval_info.json")
    assert scores == expected and score_summary(scores)["mean"] == overall["avg_sum_reward"], (scores, metrics)
