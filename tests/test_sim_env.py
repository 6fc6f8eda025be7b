"""The simulated tabletop as a gymnasium env: API contract, determinism, the staged scorer."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from claw_sim.tasks import (
    TASKS,
    SceneState,
    StageTracker,
    cup_grasped,
    cup_over_duck,
    duck_in_target,
    get_task,
)


@pytest.fixture(params=["ur5e", "hand"])
def env(request):
    from claw_sim.env import ClawTabletopEnv

    env = ClawTabletopEnv("push_and_cover_duck", embodiment=request.param)
    yield env
    env.close()


def test_env_config_imports_no_simulator():
    """Every lerobot CLI imports claw_sim.env_config: it must not load MuJoCo, dm_control or ogbench."""
    code = (
        "import sys, claw_sim.env_config as c; "
        "heavy = [m for m in ('mujoco', 'dm_control', 'ogbench') if m in sys.modules]; "
        "assert not heavy, heavy; print(c.ClawUR5EnvConfig().gym_id)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("claw_sim/PushDuck-v0")


def test_env_config_features_and_bad_task():
    from claw_sim.env_config import ClawUR5EnvConfig

    cfg = ClawUR5EnvConfig(task="cover_duck", image_size=32, episode_length=7)
    assert cfg.features["pixels/front"].shape == (32, 32, 3)
    assert cfg.features_map["pixels/front"] == "observation.images.front"
    assert cfg.features_map["agent_pos"] == "observation.state"
    assert cfg.gym_kwargs["max_episode_steps"] == 7
    with pytest.raises(ValueError, match="push_and_cover_duck"):
        ClawUR5EnvConfig(task="push_cube")


def test_gymnasium_env_checker(env):
    from gymnasium.utils.env_checker import check_env

    check_env(env, skip_render_check=False)


def test_observation_contract(env):
    obs, info = env.reset(seed=0)
    front = obs["pixels"]["front"]
    assert front.shape == (64, 64, 3) and front.dtype == np.uint8
    assert obs["agent_pos"].dtype == np.float32
    assert obs["agent_pos"].shape == ((7,) if env.embodiment == "ur5e" else (4,))
    assert env.observation_space.contains(obs)
    assert front.std() > 5, "the camera sees a flat image"
    assert np.array_equal(env.render(), front)
    assert env.metadata["render_fps"] == 10
    assert env.task_description == TASKS["push_and_cover_duck"].instruction
    assert set(info) >= {"is_success", "score", "stages"} and info["score"] == 0 and not info["is_success"]
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and not terminated and not truncated


def test_wrist_camera_and_image_size():
    from claw_sim.env import ClawTabletopEnv

    env = ClawTabletopEnv("push_duck", image_size=32, wrist_camera=True)
    obs, _ = env.reset(seed=1)
    assert obs["pixels"]["front"].shape == obs["pixels"]["wrist"].shape == (32, 32, 3)
    assert not np.array_equal(obs["pixels"]["front"], obs["pixels"]["wrist"])
    env.close()


def test_same_seed_same_frames_and_states():
    from claw_sim.env import ClawTabletopEnv

    actions = np.random.default_rng(0).uniform(-1, 1, (12, 4)).astype(np.float32)

    def rollout(seed):
        env = ClawTabletopEnv("cover_duck")
        obs, _ = env.reset(seed=seed)
        frames, states = [obs["pixels"]["front"]], [obs["agent_pos"]]
        for a in actions:
            obs, *_ = env.step(a)
            frames.append(obs["pixels"]["front"])
            states.append(obs["agent_pos"])
        qpos = env.data.qpos.copy()
        env.close()
        return np.stack(frames), np.stack(states), qpos

    f1, s1, q1 = rollout(5)
    f2, s2, q2 = rollout(5)
    f3, _, _ = rollout(6)
    assert np.array_equal(f1, f2) and np.array_equal(s1, s2) and np.array_equal(q1, q2)
    assert not np.array_equal(f1[0], f3[0]), "another seed must give another layout"


def test_actions_move_the_end_effector_as_documented():
    from claw_sim.env import MAX_DELTA, ClawTabletopEnv

    env = ClawTabletopEnv("push_duck")
    env.reset(seed=2)
    start = env.ee_pos
    for _ in range(5):
        env.step(np.array([1.0, 0.0, -0.5, -1.0], np.float32))
    moved = env.ee_pos - start
    assert moved[0] > 3 * MAX_DELTA and moved[2] < -1.5 * MAX_DELTA and abs(moved[1]) < 0.01
    for _ in range(8):
        env.step(np.array([0.0, 0.0, 0.0, 1.0], np.float32))
    assert env.closure > 0.5, "grip=+1 closes the gripper"
    env.close()


def test_gym_ids_registered_with_time_limits():
    import claw_sim.env_config  # noqa: F401

    env = gym.make("claw_sim/PushDuck-v0", max_episode_steps=3)
    env.reset(seed=0)
    truncated = [env.step(env.action_space.sample())[3] for _ in range(3)]
    assert truncated == [False, False, True]
    env.close()


# -- the scorer on constructed states --------------------------------------------------------------


def _state(duck=(0.4, 0.0, 0.0), cup=(0.5, 0.2, 0.0), up=1.0, target=(0.4, 0.0), held=False):
    return SceneState(np.array(duck), np.array(cup), up, np.array(target), held)


def test_predicates():
    assert duck_in_target(_state(duck=(0.45, 0.05, 0.0)))
    assert not duck_in_target(_state(duck=(0.47, 0.0, 0.0)))
    assert cup_over_duck(_state(cup=(0.41, 0.0, 0.001)))
    assert not cup_over_duck(_state(cup=(0.41, 0.0, 0.05))), "a cup held above the duck does not cover it"
    assert not cup_over_duck(_state(cup=(0.45, 0.0, 0.001))), "too far off the duck"
    assert not cup_over_duck(_state(cup=(0.4, 0.0, 0.001), up=-1.0)), "an upturned cup does not cover"
    assert cup_grasped(_state(cup=(0.5, 0.2, 0.03), held=True))
    assert not cup_grasped(_state(cup=(0.5, 0.2, 0.0), held=True)), "touching is not lifting"
    assert not cup_grasped(_state(cup=(0.5, 0.2, 0.03), held=False))


def test_stage_tracker_counts_in_order_and_latches():
    tracker = StageTracker(get_task("push_and_cover_duck"))
    away = (0.3, 0.2)
    # The cup over the duck before the duck is in the target scores nothing: stages count in order.
    assert tracker.update(_state(duck=(0.3, 0.2, 0.0), cup=(0.3, 0.2, 0.0), target=(0.5, 0.0))) == 0
    assert tracker.update(_state(target=(0.4, 0.0))) == 1 and tracker.score == 1
    # Stage 1 stays counted when the duck later leaves the target.
    assert tracker.update(_state(duck=(*away, 0.0))) == 0 and tracker.score == 1
    assert tracker.update(_state(duck=(*away, 0.0), cup=(0.5, 0.0, 0.05), held=True)) == 1
    assert not tracker.done
    assert tracker.update(_state(duck=(*away, 0.0), cup=(*away, 0.0))) == 1
    assert tracker.score == 3 and tracker.done
    tracker.reset()
    assert tracker.score == 0
    single = StageTracker(get_task("cover_duck"))
    assert single.update(_state(cup=(0.4, 0.0, 0.0))) == 1 and single.done


def test_unknown_task_is_a_clear_error():
    with pytest.raises(ValueError, match="push_duck"):
        get_task("stack_blocks")
