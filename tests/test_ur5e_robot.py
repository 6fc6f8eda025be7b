"""`claw_ur5e` on a fake RTDE controller: connect checks, latched stops, limits, the servo loop, disconnect,
the Robotiq socket client on 127.0.0.1, the teleoperators' actions, and the plugin's light import."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import lerobot_policy_claw  # noqa: F401  (registers the types)
from lerobot_policy_claw.claw_ur5e import claw_ur5e as robot_mod
from lerobot_policy_claw.claw_ur5e.claw_ur5e import ClawUR5e, RobotStoppedError
from lerobot_policy_claw.claw_ur5e.config_claw_ur5e import EE_ACTION_KEYS, JOINT_KEYS, ClawUR5eConfig
from lerobot_policy_claw.claw_ur5e.gripper import NoGripper, RobotiqGripper
from lerobot_policy_claw.claw_ur5e.rtde_backend import CONTROL_METHODS, INSTALL_HINT, RECEIVE_METHODS

START = np.array([0.4, 0.0, 0.2])


class FakeRTDE:
    """Control + receive of an ideal arm: a servoL target is reached at once; flags stand for the pendant."""

    def __init__(self):
        self.robot_mode = 7
        self.safety_bits = 1
        self.protective = False
        self.emergency = False
        self.speed_scaling = 1.0
        self.pose = [*START, 0.0, 3.14159, 0.0]
        self.q = [0.0, -1.5, 1.5, -1.5, -1.5, 0.0]
        self.qd = [0.0] * 6
        self.calls: list[tuple] = []
        self.fail_on: set[str] = set()
        self.control = self.receive = self
        self.gripper = NoGripper()

    def _log(self, name, *args):
        self.calls.append((name, *args))
        if name in self.fail_on:
            raise RuntimeError(f"{name} failed")

    def names(self) -> list[str]:
        return [c[0] for c in self.calls]

    # receive
    def getRobotMode(self):  # noqa: N802
        return self.robot_mode

    def getSafetyStatusBits(self):  # noqa: N802
        return self.safety_bits

    def isProtectiveStopped(self):  # noqa: N802
        return self.protective

    def isEmergencyStopped(self):  # noqa: N802
        return self.emergency

    def getSpeedScaling(self):  # noqa: N802
        return self.speed_scaling

    def getActualQ(self):  # noqa: N802
        return list(self.q)

    def getActualQd(self):  # noqa: N802
        return list(self.qd)

    def getActualTCPPose(self):  # noqa: N802
        return list(self.pose)

    # control
    def servoL(self, pose, speed, acc, dt, lookahead, gain):  # noqa: N802
        self._log("servoL", list(pose), dt)
        self.pose = list(pose)

    def servoJ(self, q, speed, acc, dt, lookahead, gain):  # noqa: N802
        self._log("servoJ", list(q), dt)
        self.q = list(q)

    def servoStop(self, a=10.0):  # noqa: N802
        self._log("servoStop")

    def setWatchdog(self, hz):  # noqa: N802
        self._log("setWatchdog", hz)

    def kickWatchdog(self):  # noqa: N802
        self._log("kickWatchdog")

    def stopScript(self):  # noqa: N802
        self._log("stopScript")

    def disconnect(self):
        self._log("disconnect")

    def read_front(self):
        return np.zeros((120, 160, 3), np.uint8)

    def close(self):
        self._log("close")


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


@pytest.fixture
def fake(monkeypatch):
    fake = FakeRTDE()
    monkeypatch.setattr(ClawUR5e, "_open_backend", lambda self: fake)
    return fake


def make_robot(tmp_path, start_thread=False, monkeypatch=None, **overrides) -> ClawUR5e:
    robot = ClawUR5e(ClawUR5eConfig(calibration_dir=tmp_path, **overrides))
    if not start_thread:
        robot._start_servo_thread = lambda: None  # the test ticks the servo loop itself
    robot._clock = Clock()
    return robot


def ee_action(dx=0.0, dy=0.0, dz=0.0, grip=-1.0) -> dict:
    return dict(zip(EE_ACTION_KEYS, (dx, dy, dz, grip)))


# ------------------------------------------------------------------------------------------- connect


def test_features_match_the_simulator(tmp_path):
    robot = ClawUR5e(ClawUR5eConfig(calibration_dir=tmp_path))
    obs = robot.observation_features
    assert list(obs) == [*JOINT_KEYS, "gripper.pos", "front"] and obs["front"] == (64, 64, 3)
    assert list(robot.action_features) == ["dx.vel", "dy.vel", "dz.vel", "gripper.vel"]
    # Everything LeRobot's rollout keeps (.pos / .vel scalars and the camera) is the whole feature set.
    assert all(k.endswith((".pos", ".vel")) for k in [*robot.action_features, *JOINT_KEYS])


@pytest.mark.parametrize("field,value,words", [("robot_mode", 5, "robot mode is 5"), ("safety_bits", 1 | 4, "safety")])
def test_connect_refuses_unless_running_and_normal(fake, tmp_path, field, value, words):
    setattr(fake, field, value)
    robot = make_robot(tmp_path)
    with pytest.raises(ConnectionError, match=words):
        robot.connect()
    assert not robot.is_connected
    assert "stopScript" in fake.names()  # a refused connect still stops what it opened


def test_connect_refuses_outside_the_workspace(fake, tmp_path):
    fake.pose = [0.1, 0.0, 0.2, 0.0, 3.14159, 0.0]  # 10 cm nearer the base than the box allows
    with pytest.raises(ConnectionError, match="outside the workspace box"):
        make_robot(tmp_path).connect()


def test_target_never_leads_by_more_than_the_slack(fake, tmp_path):
    robot = make_robot(tmp_path, ee_speed_cap=1.0)
    robot.connect()
    fake.servoL = lambda pose, *args: fake.calls.append(("servoL", list(pose)))  # a blocked arm
    robot.send_action(ee_action(dx=1.0))
    for _ in range(5):
        robot.servo_tick(0.1)
    assert fake.calls[-2][1][0] == pytest.approx(START[0] + 0.05)  # 5 cm ahead, not 15
    robot.disconnect()


def test_pendant_slider_below_full_speed_warns(fake, tmp_path, caplog):
    fake.speed_scaling = 0.2
    robot = make_robot(tmp_path)
    with caplog.at_level(logging.WARNING, logger=robot_mod.__name__):
        robot.connect()
    assert "speed slider is at 20 %" in caplog.text
    robot.disconnect()


# ------------------------------------------------------------------------------------------- stops


@pytest.mark.parametrize("flag,words", [("protective", "protective stop"), ("emergency", "emergency stop")])
def test_stop_raises_on_every_call_and_never_unlocks(fake, tmp_path, flag, words):
    robot = make_robot(tmp_path)
    robot.connect()
    robot.get_observation()
    setattr(fake, flag, True)
    with pytest.raises(RobotStoppedError, match=words):
        robot.send_action(ee_action(dx=1.0))
    assert "servoStop" in fake.names()
    setattr(fake, flag, False)  # cleared on the pendant: the robot still refuses until a reconnect
    for call in (robot.get_observation, lambda: robot.send_action(ee_action()), lambda: robot.servo_tick(0.01)):
        with pytest.raises(RobotStoppedError, match=words):
            call()
    robot.disconnect()
    robot.connect()  # a new connect with normal status clears the latch
    robot.get_observation()
    robot.disconnect()


def test_servo_thread_stops_on_protective_stop(fake, tmp_path):
    robot = make_robot(tmp_path, start_thread=True, servo_hz=200)
    robot._clock = time.monotonic
    robot.connect()
    robot.send_action(ee_action(dx=0.5))
    time.sleep(0.1)
    fake.protective = True
    deadline = time.monotonic() + 2.0
    while robot._servo_thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not robot._servo_thread.is_alive()
    n = len(fake.names())
    time.sleep(0.05)
    assert "servoL" not in fake.names()[n:] and "servoStop" in fake.names()
    with pytest.raises(RobotStoppedError):
        robot.get_observation()
    robot.disconnect()


# ------------------------------------------------------------------------------------------- limits


def test_workspace_box_clips_the_target(fake, tmp_path):
    robot = make_robot(tmp_path, ee_speed_cap=1.0)
    robot.connect()
    robot.send_action(ee_action(dx=1.0, dz=-1.0))
    for _ in range(40):
        robot.servo_tick(0.1)
    last = [c for c in fake.calls if c[0] == "servoL"][-1][1]
    assert last[0] == pytest.approx(0.7) and last[2] == pytest.approx(0.012)  # the sim's box
    robot.disconnect()


def test_ee_speed_cap(fake, tmp_path):
    robot = make_robot(tmp_path, ee_speed_cap=0.2)
    robot.connect()
    sent = robot.send_action(ee_action(1.0, 1.0, 1.0))
    assert np.linalg.norm([sent[k] for k in EE_ACTION_KEYS[:3]]) * 0.3 == pytest.approx(0.2)
    robot.servo_tick(0.1)
    step = np.array([c for c in fake.calls if c[0] == "servoL"][-1][1][:3]) - START
    assert np.linalg.norm(step) == pytest.approx(0.02)
    robot.disconnect()


def test_joint_speed_cap(fake, tmp_path):
    robot = make_robot(tmp_path, joint_speed_cap=0.5)
    robot.connect()
    robot.send_action(ee_action(dx=1.0))
    fake.qd = [0.0, 0.9, 0.0, 0.0, 0.0, 0.0]  # a joint faster than the cap: the target holds
    robot.servo_tick(0.1)
    assert [c for c in fake.calls if c[0] == "servoL"][-1][1][:3] == pytest.approx(START)
    fake.qd = [0.0] * 6
    robot.servo_tick(0.1)
    assert [c for c in fake.calls if c[0] == "servoL"][-1][1][0] == pytest.approx(START[0] + 0.03)
    # The joint-position form never moves a joint faster than the cap.
    q0 = np.array(fake.q)
    robot.send_action(dict(zip(JOINT_KEYS, q0 + 1.0)))
    robot.servo_tick(0.1)
    assert np.array(fake.q) - q0 == pytest.approx(np.full(6, 0.05))
    robot.disconnect()


def test_stale_command_holds(fake, tmp_path):
    robot = make_robot(tmp_path, stale_after_s=0.3)
    robot.connect()
    robot.send_action(ee_action(dy=1.0))
    xs = []
    for _ in range(6):
        robot._clock.t += 0.1
        robot.servo_tick(0.1)
        xs.append(fake.pose[1])
    # Three fresh ticks at 3 cm each, then the command is stale and the arm holds where it is.
    assert np.diff([0.0, *xs]) == pytest.approx([0.03, 0.03, 0.03, 0.0, 0.0, 0.0])
    assert "kickWatchdog" in fake.names()
    robot.disconnect()


def test_mixed_or_unknown_action_refused(fake, tmp_path):
    robot = make_robot(tmp_path)
    robot.connect()
    with pytest.raises(ValueError, match="mixed action"):
        robot.send_action({**ee_action(), "elbow.pos": 0.0})
    with pytest.raises(ValueError, match="unknown"):
        robot.send_action({"x.pos": 1.0})
    robot.disconnect()


def test_task_frame_rotation(fake, tmp_path):
    robot = make_robot(tmp_path, task_frame_yaw_deg=90.0, workspace_low=[-1, -1, 0], workspace_high=[1, 1, 1])
    robot.connect()
    robot.send_action(ee_action(dx=1.0))
    robot.servo_tick(0.1)
    assert np.array(fake.pose[:3]) - START == pytest.approx([0.0, 0.03, 0.0], abs=1e-9)  # task +x = base +y
    robot.disconnect()


# ------------------------------------------------------------------------------------------- disconnect


def test_disconnect_always_stops_servo_and_script(fake, tmp_path):
    robot = make_robot(tmp_path)
    robot.connect()
    fake.fail_on = {"servoStop", "disconnect"}
    robot.disconnect()
    names = fake.names()
    assert names.index("servoStop") < names.index("stopScript") and "close" in names
    assert not robot.is_connected


def test_observation_is_cropped_to_the_policy_size(fake, tmp_path):
    robot = make_robot(tmp_path, image_size=32)
    robot.connect()
    obs = robot.get_observation()
    assert obs["front"].shape == (32, 32, 3) and obs["gripper.pos"] == 0.0
    robot.disconnect()


# ------------------------------------------------------------------------------------------- ur_rtde


def test_missing_ur_rtde_names_the_extra(monkeypatch):
    from lerobot_policy_claw.claw_ur5e import rtde_backend

    monkeypatch.setitem(sys.modules, "rtde_control", None)  # as if not installed
    with pytest.raises(ImportError, match=INSTALL_HINT.replace("[", r"\[").replace("]", r"\]")):
        rtde_backend.import_rtde()


def test_refused_control_script_closes_receive_and_says_why(monkeypatch):
    import types

    from lerobot_policy_claw.claw_ur5e.rtde_backend import RTDEBackend

    closed = []

    class Receive:
        def __init__(self, ip):
            pass

        def disconnect(self):
            closed.append("receive")

    def refuse(ip):
        raise RuntimeError("RTDE control script is not running")

    monkeypatch.setitem(sys.modules, "rtde_receive", types.SimpleNamespace(RTDEReceiveInterface=Receive))
    monkeypatch.setitem(sys.modules, "rtde_control", types.SimpleNamespace(RTDEControlInterface=refuse))
    with pytest.raises(ConnectionError, match="10.0.0.7 answers but refused the RTDE control script"):
        RTDEBackend("10.0.0.7", gripper="none")
    assert closed == ["receive"]


def test_ur_rtde_has_every_method_and_fails_fast_on_a_dead_address():
    rtde_control = pytest.importorskip("rtde_control")
    rtde_receive = pytest.importorskip("rtde_receive")
    for cls, names in ((rtde_receive.RTDEReceiveInterface, RECEIVE_METHODS),
                       (rtde_control.RTDEControlInterface, CONTROL_METHODS)):
        assert [n for n in names if not hasattr(cls, n)] == []
    from lerobot_policy_claw.claw_ur5e.rtde_backend import RTDEBackend

    start = time.monotonic()
    policy = os.sched_getscheduler(0)
    with pytest.raises(ConnectionError, match=r"127\.0\.0\.1.*--robot.robot_ip"):
        RTDEBackend("127.0.0.1", gripper="none")
    assert time.monotonic() - start < 10
    # ur_rtde made the calling thread SCHED_FIFO; the backend gives it its own policy back (else every
    # later child of this process, e.g. the rest of the test suite, runs at real-time priority).
    assert os.sched_getscheduler(0) == policy


# ------------------------------------------------------------------------------------------- gripper


class FakeURCap(threading.Thread):
    """The Robotiq URCap's line protocol on 127.0.0.1 (activates on ACT 1, reports POS as set)."""

    def __init__(self):
        super().__init__(daemon=True)
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.vars = {"STA": 0, "POS": 0, "ACT": 0, "GTO": 0, "SPE": 0, "FOR": 0}
        self.lines: list[str] = []

    def run(self):
        conn, _ = self.server.accept()
        with conn, conn.makefile("rw") as f:
            for line in f:
                line = line.strip()
                self.lines.append(line)
                verb, var, *value = line.split()
                if verb == "SET":
                    self.vars[var] = int(value[0])
                    if var == "ACT" and value[0] == "1":
                        self.vars["STA"] = 3
                    f.write("ack\n")
                else:
                    f.write(f"{var} {self.vars[var]}\n")
                f.flush()


def test_robotiq_client_against_a_fake_urcap():
    server = FakeURCap()
    server.start()
    gripper = RobotiqGripper("127.0.0.1", server.port, speed=200, force=50)
    gripper.connect()
    assert server.vars["STA"] == 3 and server.vars["GTO"] == 1 and server.vars["SPE"] == 200
    gripper.move(1.0)
    gripper.move(1.0)  # unchanged: not sent again
    assert server.vars["POS"] == 255 and server.lines.count("SET POS 255") == 1
    gripper.move(0.5)
    assert gripper.closure() == pytest.approx(128 / 255)
    gripper.disconnect()


def test_robotiq_client_names_the_fix_when_nothing_listens():
    with socket.create_server(("127.0.0.1", 0)) as s:
        port = s.getsockname()[1]
    with pytest.raises(RuntimeError, match="--robot.gripper=none"):
        RobotiqGripper("127.0.0.1", port, timeout_s=0.5).connect()


# ------------------------------------------------------------------------------------------- teleoperators


def test_teleoperators_emit_the_robot_action_keys(tmp_path):
    from lerobot.teleoperators.utils import make_teleoperator_from_config

    from lerobot_policy_claw.claw_ur5e_teleop.claw_ur5e_teleop import KeyState, spacemouse_move
    from lerobot_policy_claw.claw_ur5e_teleop.config_claw_ur5e_teleop import (
        ClawReplayConfig,
        ClawSpacemouseConfig,
    )

    rows = [[0.5, 0.0, 0.0, -1.0], [0.0, -2.0, 0.0, 1.0]]
    (tmp_path / "a.json").write_text(json.dumps(rows))
    replay = make_teleoperator_from_config(ClawReplayConfig(actions_path=str(tmp_path / "a.json"),
                                                            calibration_dir=tmp_path))
    replay.connect()
    got = [replay.get_action() for _ in range(3)]
    assert list(replay.action_features) == list(EE_ACTION_KEYS) == list(got[0])
    assert [list(g.values()) for g in got] == [rows[0], [0.0, -1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]

    class State:
        x, y, z, roll, pitch, yaw = 0.05, 0.55, -1.0, 0.0, 0.0, 0.0

    cfg = ClawSpacemouseConfig(dead_zone=0.1)  # dx = -y, dy = x, dz = z
    assert spacemouse_move(State, cfg) == pytest.approx([-0.5, 0.0, -1.0])

    keys = KeyState(speed=0.5, hold_s=0.6)
    keys.press("w", 0.0)
    keys.press("g", 0.0)
    assert keys.move(0.5) == pytest.approx([0.5, 0, 0]) and keys.grip == 1.0
    assert keys.move(0.7) == pytest.approx([0, 0, 0])


def test_plugin_import_stays_light():
    code = ("import sys, lerobot_policy_claw; heavy = [m for m in ('mujoco', 'rtde_control', 'rtde_receive', "
            "'pyspacemouse', 'claw_sim.env') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_spacemouse_through_a_fake_pyspacemouse(monkeypatch, tmp_path):
    import types

    from lerobot_policy_claw.claw_ur5e_teleop.claw_ur5e_teleop import ClawSpacemouse
    from lerobot_policy_claw.claw_ur5e_teleop.config_claw_ur5e_teleop import ClawSpacemouseConfig

    class Device:  # pyspacemouse 2: open() returns the device
        closed = False

        def read(self):
            return types.SimpleNamespace(x=0.0, y=1.0, z=0.0, roll=0, pitch=0, yaw=0, buttons=[1, 0])

        def close(self):
            Device.closed = True

    teleop = ClawSpacemouse(ClawSpacemouseConfig(calibration_dir=tmp_path))
    monkeypatch.setitem(sys.modules, "pyspacemouse", None)
    with pytest.raises(ImportError, match=r"lerobot_policy_claw\[spacemouse\]"):
        teleop.connect()
    monkeypatch.setitem(sys.modules, "pyspacemouse", types.SimpleNamespace(open=lambda: Device()))
    teleop.connect()
    assert teleop.get_action() == {"dx.vel": -1.0, "dy.vel": 0.0, "dz.vel": 0.0, "gripper.vel": 1.0}
    teleop.disconnect()
    assert Device.closed


def test_keyboard_reads_keys_from_a_terminal(monkeypatch, tmp_path):
    import os
    import pty

    from lerobot_policy_claw.claw_ur5e_teleop.claw_ur5e_teleop import ClawKeyboard
    from lerobot_policy_claw.claw_ur5e_teleop.config_claw_ur5e_teleop import ClawKeyboardConfig

    master, slave = pty.openpty()
    with open(slave) as tty_in:
        monkeypatch.setattr(sys, "stdin", tty_in)
        teleop = ClawKeyboard(ClawKeyboardConfig(speed=0.5, calibration_dir=tmp_path))
        teleop.connect()
        os.write(master, b"dg")
        time.sleep(0.05)
        assert teleop.get_action() == {"dx.vel": 0.0, "dy.vel": -0.5, "dz.vel": 0.0, "gripper.vel": 1.0}
        teleop.disconnect()
    os.close(master)
