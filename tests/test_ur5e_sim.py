"""`claw_ur5e --robot.backend=sim`: the action means what it means in `ClawTabletopEnv`, and LeRobot's own
CLIs (teleoperate, record, train, rollout) run on it end to end as subprocesses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from tiny_policies import TINY_ACT_FLAGS

import lerobot_policy_claw  # noqa: F401  (registers the types, as the CLIs do)
from claw_sim.env import MAX_DELTA, WORKSPACE, ClawTabletopEnv
from lerobot_policy_claw.claw_ur5e.claw_ur5e import ClawUR5e, RobotStoppedError
from lerobot_policy_claw.claw_ur5e.config_claw_ur5e import (
    EE_ACTION_KEYS,
    SIM_EE_SPEED,
    SIM_WORKSPACE_HIGH,
    SIM_WORKSPACE_LOW,
    ClawUR5eConfig,
)

SEED = 3
SIM_FLAGS = ["--robot.type=claw_ur5e", "--robot.backend=sim", "--robot.sim_seed=3"]


def action_sequence(n: int = 40) -> np.ndarray:
    rng = np.random.default_rng(0)
    actions = np.clip(rng.normal(0.0, 0.6, (n, 4)), -1, 1)
    actions[:, 3] = np.where(np.arange(n) < n // 2, -1.0, 1.0)  # open, then close
    return actions


def env_trajectory(actions: np.ndarray) -> tuple[np.ndarray, float]:
    env = ClawTabletopEnv(task="push_duck", layout="wide")
    env.reset(seed=SEED)
    out = []
    for a in actions:
        env.step(a)
        out.append(env.ee_pos)
    closure = env.closure
    env.close()
    return np.array(out), closure


def robot_trajectory(tmp_path: Path, actions: np.ndarray, servo_hz: int, from_env_target: bool):
    """The robot on the sim backend, its servo loop ticked by hand at `servo_hz` (no thread, no clock)."""
    robot = ClawUR5e(ClawUR5eConfig(backend="sim", sim_seed=SEED, servo_hz=servo_hz, ee_speed_cap=1.0,
                                    calibration_dir=tmp_path))
    robot._start_servo_thread = lambda: None
    robot._clock = lambda: 0.0  # every command stays fresh
    robot.connect()
    sim = robot._backend
    if from_env_target:  # start from the env's commanded point instead of the measured one (~2 mm apart)
        robot._target = sim.env._ee_target.copy()
    out = []
    for a in actions:
        robot.send_action(dict(zip(EE_ACTION_KEYS, a)))
        for _ in range(servo_hz // 10):
            robot.servo_tick(1.0 / servo_hz)
        out.append(np.array(sim.getActualTCPPose()[:3]))
    closure = sim.gripper.closure()
    robot.disconnect()
    return np.array(out), closure


def test_defaults_are_the_simulators():
    assert np.allclose([SIM_WORKSPACE_LOW, SIM_WORKSPACE_HIGH], WORKSPACE)
    assert SIM_EE_SPEED == pytest.approx(MAX_DELTA * 10)  # 3 cm per step at the sim's 10 Hz


def test_same_actions_same_end_effector_trajectory(tmp_path):
    actions = action_sequence()
    ref, ref_closure = env_trajectory(actions)
    # One servo tick per 10 Hz step: the same rule on the same physics, to rounding.
    exact, closure = robot_trajectory(tmp_path, actions, servo_hz=10, from_env_target=True)
    assert np.abs(exact - ref).max() < 1e-6 and closure == pytest.approx(ref_closure, abs=1e-6)
    # From the measured start point (what the real arm does) the path is offset by the env's settling.
    measured, _ = robot_trajectory(tmp_path, actions, servo_hz=10, from_env_target=False)
    assert np.abs(measured - ref).max() < 0.003
    # At the sim backend's default 50 Hz the arm follows a smoother ramp of the same targets:
    # within half a full-scale step of the env at every step, and the same place at the end.
    smooth, _ = robot_trajectory(tmp_path, actions, servo_hz=50, from_env_target=True)
    assert np.abs(smooth - ref).max() < MAX_DELTA / 2
    assert np.abs(smooth[-1] - ref[-1]).max() < 0.01


def test_sim_protective_stop_latches(tmp_path):
    robot = ClawUR5e(ClawUR5eConfig(backend="sim", calibration_dir=tmp_path))
    robot.connect()
    robot._backend.protective_stopped = True
    with pytest.raises(RobotStoppedError):
        robot.get_observation()
    robot._backend.protective_stopped = False
    with pytest.raises(RobotStoppedError):
        robot.send_action(dict.fromkeys(EE_ACTION_KEYS, 0.0))
    sim = robot._backend
    robot.disconnect()
    assert "servoStop" in sim.calls and "stopScript" in sim.calls


def test_help_lists_the_robot_and_teleoperators():
    for command in ("lerobot-record", "lerobot-rollout"):
        text = run_cli([command, "--help"], timeout=120).stdout
        for name in ("claw_ur5e", "claw_spacemouse", "claw_keyboard", "claw_replay"):
            assert name in text, f"{command} --help does not list {name}"


@pytest.mark.slow
def test_teleoperate_record_finetune_rollout(tmp_path):
    """The hardware workflow of docs/reference/ur5e.md with the sim backend and the replay teleoperator."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from test_claw_act import make_latent_dataset  # the tests' stand-in for a claw-relabel output

    env = {"HF_LEROBOT_CALIBRATION": str(tmp_path / "calibration")}
    proc = run_cli(["lerobot-teleoperate", *SIM_FLAGS, "--teleop.type=claw_replay", "--fps=10",
                    "--teleop_time_s=2"], env=env, timeout=120)
    assert "ClawUR5e disconnected" in proc.stdout + proc.stderr

    root = tmp_path / "demos"
    run_cli(["lerobot-record", *SIM_FLAGS, "--teleop.type=claw_replay", "--dataset.repo_id=local/ur5e_demos",
             f"--dataset.root={root}", "--dataset.single_task=push the duck", "--dataset.fps=10",
             "--dataset.num_episodes=2", "--dataset.episode_time_s=2", "--dataset.reset_time_s=0",
             "--dataset.push_to_hub=false", "--display_data=false", "--play_sounds=false"], env=env, timeout=180)
    dataset = LeRobotDataset("local/ur5e_demos", root=root, video_backend="pyav")
    assert dataset.num_episodes == 2 and dataset.num_frames >= 30
    # The simulator's demo features (claw-sim-record): the same shapes, in the same order.
    assert dataset.features["action"]["shape"] == (4,)
    assert dataset.features["action"]["names"] == list(EE_ACTION_KEYS)
    assert dataset.features["observation.state"]["shape"] == (7,)
    assert dataset.features["observation.images.front"]["shape"] == (64, 64, 3)
    item = dataset[0]
    assert item["observation.images.front"].shape == (3, 64, 64)

    run = ["--policy.device=cpu", "--wandb.enable=false", "--num_workers=0", "--dataset.video_backend=pyav",
           "--batch_size=8", "--steps=4", "--save_freq=4", "--policy.push_to_hub=false"]
    latents = make_latent_dataset(tmp_path / "latents", episodes=2, length=16)
    run_cli(["lerobot-train", f"--dataset.repo_id={latents[0]}", f"--dataset.root={latents[1]}",
             "--policy.type=claw_act", *TINY_ACT_FLAGS, *run, f"--output_dir={tmp_path / 'pretrain'}"])
    pretrained = tmp_path / "pretrain" / "checkpoints" / "last" / "pretrained_model"
    run_cli(["lerobot-train", "--dataset.repo_id=local/ur5e_demos", f"--dataset.root={root}",
             f"--policy.path={pretrained}", "--policy.stage=finetune", *run,
             f"--output_dir={tmp_path / 'finetune'}"])
    finetuned = tmp_path / "finetune" / "checkpoints" / "last" / "pretrained_model"

    proc = run_cli(["lerobot-rollout", "--strategy.type=base", f"--policy.path={finetuned}",
                    "--policy.device=cpu", *SIM_FLAGS, "--task=push the duck", "--fps=10", "--duration=2",
                    "--play_sounds=false"], env=env, timeout=180)
    log = proc.stdout + proc.stderr
    assert "Rollout finished" in log and "joint-position form" in log  # rollout's return home
    assert "Could not return to initial position" not in log
