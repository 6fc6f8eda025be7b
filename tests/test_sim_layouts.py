"""The layout families of the simulated tabletop (`claw_sim.tasks.LAYOUTS`): what each one draws, and
that the flag reaches the environment through every entry point (env, claw-sim-record, --env.layout)."""

from __future__ import annotations

import numpy as np
import pytest

from claw_sim.tasks import LAYOUTS, OBJECT_BOUNDS, TASKS, sample_layout


def _draws(task: str, layout: str, n: int = 200) -> dict[str, np.ndarray]:
    ls = [sample_layout(task, np.random.default_rng(seed), layout) for seed in range(n)]
    return {k: np.array([d[k] for d in ls]) for k in ls[0]}


@pytest.mark.parametrize("task", sorted(TASKS))
def test_table_layout_is_one_setup_with_jitter(task):
    d = _draws(task, "table")
    # duck in an 8 x 8 cm patch, cup in another, target 12-16 cm further from the base within +-20 deg
    assert np.all(d["duck"] >= [0.33, -0.12]) and np.all(d["duck"] <= [0.41, -0.04])
    assert np.all(d["cup"] >= [0.40, 0.14]) and np.all(d["cup"] <= [0.48, 0.22])
    push = d["target"] - d["duck"]
    dist, heading = np.linalg.norm(push, axis=1), np.degrees(np.arctan2(push[:, 1], push[:, 0]))
    assert np.all((dist >= 0.12 - 1e-9) & (dist <= 0.16 + 1e-9)) and np.all(np.abs(heading) <= 20 + 1e-6)
    assert np.all(d["target"] >= OBJECT_BOUNDS[0]) and np.all(d["target"] <= OBJECT_BOUNDS[1])
    # the seed still decides the draw: 200 seeds give 200 different layouts, headings over the full circle
    assert len(np.unique(d["duck"].round(6), axis=0)) == 200
    assert d["duck_yaw"].min() < -2.5 and d["duck_yaw"].max() > 2.5


def test_wide_layout_spans_the_workspace_and_is_the_default():
    d = _draws("push_duck", "wide")
    push = d["target"] - d["duck"]
    heading = np.degrees(np.arctan2(push[:, 1], push[:, 0]))
    assert heading.min() < -150 and heading.max() > 150, "wide: pushes in every direction"
    assert np.ptp(d["duck"][:, 1]) > 0.3, "wide: the duck anywhere across the table"
    for seed in range(20):  # the default is the wide family, draw for draw
        a = sample_layout("push_duck", np.random.default_rng(seed))
        b = sample_layout("push_duck", np.random.default_rng(seed), "wide")
        assert all(np.array_equal(a[k], b[k]) for k in a)


def test_unknown_layout_is_refused_everywhere():
    from claw_sim.env_config import ClawUR5EnvConfig
    from claw_sim.record import RecordConfig

    with pytest.raises(ValueError, match="choose one of"):
        sample_layout("push_duck", np.random.default_rng(0), "round")
    with pytest.raises(ValueError, match="--env.layout='round'"):
        ClawUR5EnvConfig(layout="round")
    with pytest.raises(ValueError, match="--layout='round'"):
        RecordConfig(root="/tmp/x", layout="round").validate()
    assert set(LAYOUTS) == {"wide", "table"}


def test_env_layout_flag_reaches_the_environment():
    import gymnasium as gym

    from claw_sim.env_config import ClawUR5EnvConfig

    cfg = ClawUR5EnvConfig(task="push_duck", layout="table", image_size=16)
    env = gym.make(cfg.gym_id, **cfg.gym_kwargs)
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            duck = env.unwrapped.duck_pos[:2]
            assert np.all(duck >= [0.33, -0.12] - np.array(0.01)) and np.all(duck <= [0.41 + 0.01, -0.04 + 0.01]), duck
            expected = sample_layout("push_duck", np.random.default_rng(seed), "table")["target"]
            assert np.allclose(env.unwrapped.target_pos, expected)
    finally:
        env.close()
