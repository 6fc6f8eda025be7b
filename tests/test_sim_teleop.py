"""The scripted teleoperator solves each task, and the staged score counts each stage as it happens."""

import gymnasium as gym
import numpy as np
import pytest

from claw_sim.teleop import PlayOperator, ScriptedTeleop, run_episode


@pytest.mark.parametrize(
    "task,embodiment,seeds",
    [("push_duck", "ur5e", [0, 1, 2]), ("cover_duck", "ur5e", [0, 1, 2]), ("push_duck", "hand", [0, 1]),
     ("cover_duck", "hand", [0, 1])],
)
def test_teleop_solves_single_stage_tasks(task, embodiment, seeds):
    from claw_sim.env import ClawTabletopEnv

    env = ClawTabletopEnv(task, embodiment=embodiment)
    results = [run_episode(env, seed) for seed in seeds]
    env.close()
    assert all(r["success"] and r["score"] == 1 for r in results), results


def test_long_task_stages_arrive_in_order_through_gym_make():
    """Through the registered id (as lerobot-eval builds it): each stage pays 1 once, in order, so the
    episode's sum of rewards is the paper's 0-3 score."""
    import claw_sim.env_config  # noqa: F401

    env = gym.make("claw_sim/PushAndCoverDuck-v0")
    env.reset(seed=0)
    operator = ScriptedTeleop(env.unwrapped, seed=0)
    first_reached, total, info = {}, 0.0, {}
    for t in range(300):
        _, reward, terminated, truncated, info = env.step(operator.act())
        total += reward
        for k, reached in enumerate(info["stages"]):
            if reached and k not in first_reached:
                first_reached[k] = t
        if terminated or truncated:
            break
    env.close()
    assert info["score"] == 3 and info["is_success"] and terminated
    assert total == 3.0
    assert first_reached[0] < first_reached[1] < first_reached[2]


def test_teleop_is_seeded():
    from claw_sim.env import ClawTabletopEnv

    env = ClawTabletopEnv("push_duck")
    runs = []
    for _ in range(2):
        actions = []
        run_episode(env, 4, on_step=lambda obs, a: actions.append(a))  # noqa: B023  (called within this iteration)
        runs.append(np.stack(actions))
    env.close()
    assert np.array_equal(runs[0], runs[1])


def test_play_moves_the_objects():
    from claw_sim.env import ClawTabletopEnv

    env = ClawTabletopEnv("push_and_cover_duck", embodiment="ur5e")
    env.reset(seed=3)
    start = np.concatenate([env.duck_pos, env.cup_pos])
    operator = PlayOperator(env, seed=3)
    ee = []
    for _ in range(150):
        env.step(operator.act())
        ee.append(env.ee_pos)
    moved = np.abs(np.concatenate([env.duck_pos, env.cup_pos]) - start).max()
    env.close()
    assert moved > 0.03, "play should push or carry something"
    assert np.ptp(np.stack(ee), axis=0).min() > 0.05, "play should wander in every direction"
