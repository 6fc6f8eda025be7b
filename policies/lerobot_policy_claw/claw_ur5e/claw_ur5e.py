"""`claw_ur5e`: a UR5e + Robotiq 2F as a LeRobot robot with the simulator's observation and action.

`send_action` takes one of two forms and refuses a mix of them:
- end-effector velocity: `dx.vel, dy.vel, dz.vel` in [-1, 1] (x `ee_speed` m/s along the task frame) and
  `gripper.vel`, the sim's absolute grip command (-1 open, +1 closed);
- joint positions: the six `<joint>.pos` (rad) and optionally `gripper.pos` (closure in [0, 1]), the form
  LeRobot's rollout sends to return the arm to where it started.

A servo thread owns the motion: at `servo_hz` it integrates the last velocity into a pinch-point target
(held within `tracking_slack` of the measured point and inside the workspace box), sends `servoL` and
kicks the watchdog; a command older than `stale_after_s` counts as zero, so the arm holds. Every call
into the RTDE interfaces goes through one lock. A protective or emergency stop seen by any call is
latched: that call and every later one raise `RobotStoppedError` until a disconnect and a new connect.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np
from lerobot.cameras import make_cameras_from_configs
from lerobot.robots.robot import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from claw_dataset_tools.convert.video_io import fit_frame
from lerobot_policy_claw.claw_ur5e.config_claw_ur5e import (
    CAMERA_NAME,
    EE_ACTION_KEYS,
    GRIPPER_STATE_KEY,
    JOINT_KEYS,
    ClawUR5eConfig,
)
from lerobot_policy_claw.claw_ur5e.rtde_backend import ROBOT_MODE_RUNNING, SAFETY_NORMAL_BIT, SAFETY_STOP_BITS

logger = logging.getLogger(__name__)



class RobotStoppedError(RuntimeError):
    """The arm reported a protective or emergency stop (latched until a reconnect)."""


class ClawUR5e(Robot):
    config_class = ClawUR5eConfig
    name = "claw_ur5e"

    def __init__(self, config: ClawUR5eConfig):
        super().__init__(config)
        self.config = config
        self.cameras = make_cameras_from_configs(config.cameras) if config.backend == "rtde" else {}
        self._backend = None
        self._lock = threading.Lock()  # around every call into control / receive
        self._cmd_lock = threading.Lock()  # the command the servo thread reads
        self._fault: str | None = None
        self._clock = time.monotonic  # tests replace it
        self._servo_thread: threading.Thread | None = None
        self._servo_stop = threading.Event()
        self._low = np.asarray(config.workspace_low, dtype=np.float64)
        self._high = np.asarray(config.workspace_high, dtype=np.float64)
        yaw = np.deg2rad(config.task_frame_yaw_deg)
        self._rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        self._origin = np.asarray(config.task_frame_origin, dtype=np.float64)
        self._reset_command_state()

    def _reset_command_state(self) -> None:
        self._mode = "ee"  # or "joint"
        self._velocity = np.zeros(3)
        self._q_goal: np.ndarray | None = None
        self._stamp = -np.inf
        self._target: np.ndarray | None = None  # pinch point, task frame
        self._q_target: np.ndarray | None = None
        self._tcp_rotvec: np.ndarray | None = None

    # ------------------------------------------------------------------------------------ features

    @property
    def observation_features(self) -> dict:
        size = self.config.image_size
        return {**{k: float for k in JOINT_KEYS}, GRIPPER_STATE_KEY: float, CAMERA_NAME: (size, size, 3)}

    @property
    def action_features(self) -> dict:
        return {k: float for k in EE_ACTION_KEYS}

    @property
    def is_connected(self) -> bool:
        return self._backend is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # the controller is calibrated; the TCP and frame are set on the pendant

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    # ------------------------------------------------------------------------------------ connect

    def _open_backend(self):
        cfg = self.config
        if cfg.backend == "sim":
            from lerobot_policy_claw.claw_ur5e.sim_backend import SimUR5e

            return SimUR5e(cfg.sim_task, cfg.sim_layout, cfg.sim_seed, cfg.image_size, cfg.gripper)
        from lerobot_policy_claw.claw_ur5e.rtde_backend import RTDEBackend

        return RTDEBackend(cfg.robot_ip, cfg.gripper, cfg.gripper_port, cfg.gripper_speed, cfg.gripper_force)

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        self._fault = None
        self._reset_command_state()
        self._backend = self._open_backend()
        try:
            self._check_ready()
            self._warn_speed_slider()
            pose = np.asarray(self._call("receive", "getActualTCPPose"), dtype=np.float64)
            self._target = self._inside_workspace(self._to_task(pose[:3]))
            self._tcp_rotvec = pose[3:6].copy()  # the orientation is held where it was at connect
            self._call("control", "setWatchdog", self.config.watchdog_hz)
            self._backend.gripper.connect()
            for cam in self.cameras.values():
                cam.connect()
        except BaseException:
            self._shutdown()
            raise
        self._start_servo_thread()
        logger.info("%s connected (%s backend)", self, self.config.backend)

    def _check_ready(self) -> None:
        mode = int(self._call("receive", "getRobotMode"))
        if mode != ROBOT_MODE_RUNNING:
            raise ConnectionError(
                f"claw_ur5e refuses to connect: robot mode is {mode}, not {ROBOT_MODE_RUNNING} (running). "
                "Power the arm on and release the brakes on the pendant first."
            )
        bits = int(self._call("receive", "getSafetyStatusBits"))
        if not bits & SAFETY_NORMAL_BIT or bits & SAFETY_STOP_BITS:
            raise ConnectionError(
                f"claw_ur5e refuses to connect: safety status bits are {bits:#x}, not normal. "
                "Clear the stop on the pendant (and find out why it happened) first."
            )

    def _inside_workspace(self, p_task: np.ndarray, tolerance: float = 0.005) -> np.ndarray:
        """The connect-time pinch point, refused outside the box (often a wrong task frame or TCP)."""
        if np.any(p_task < self._low - tolerance) or np.any(p_task > self._high + tolerance):
            raise ConnectionError(
                f"claw_ur5e refuses to connect: the pinch point is at {np.round(p_task, 3).tolist()} m in the task "
                f"frame, outside the workspace box {self.config.workspace_low} - {self.config.workspace_high}. Jog "
                "it inside, or check the TCP and --robot.task_frame_origin / task_frame_yaw_deg (ur5e.md)."
            )
        return np.clip(p_task, self._low, self._high)

    def _warn_speed_slider(self) -> None:
        scaling = float(self._call("receive", "getSpeedScaling"))
        if scaling < self.config.min_speed_slider:
            logger.warning(
                "claw_ur5e: the pendant's speed slider is at %.0f %%: the arm moves slower than the policy "
                "expects (fine for a first run; demos and rollouts want 100 %%).", 100 * scaling,
            )

    # ------------------------------------------------------------------------------------ calls, stops

    def _call(self, iface: str, method: str, *args):
        """Every call into control / receive, under the one lock (ur_rtde's control is not thread-safe)."""
        with self._lock:
            return getattr(getattr(self._backend, iface), method)(*args)

    def _check_stops(self) -> None:
        """Raises (and latches) on a protective or emergency stop; never clears a latched one."""
        if self._fault is None:
            if self._call("receive", "isProtectiveStopped"):
                self._fault = "protective stop"
            elif self._call("receive", "isEmergencyStopped"):
                self._fault = "emergency stop"
            else:
                return
            self._servo_stop.set()
            self._stop_servo_quietly()
        raise RobotStoppedError(
            f"claw_ur5e is stopped: {self._fault}. Nothing moves until you clear it on the pendant, check "
            "why it happened, and reconnect (disconnect, then connect)."
        )

    def _stop_servo_quietly(self) -> None:
        try:
            self._call("control", "servoStop")
        except Exception as e:  # noqa: BLE001  (a stopped controller may refuse; the stop holds anyway)
            logger.warning("claw_ur5e: servoStop after a stop failed: %s", e)

    # ------------------------------------------------------------------------------------ frames

    def _to_task(self, p_base: np.ndarray) -> np.ndarray:
        return self._rot.T @ (np.asarray(p_base, dtype=np.float64) - self._origin)

    def _to_base(self, p_task: np.ndarray) -> np.ndarray:
        return self._origin + self._rot @ p_task

    # ------------------------------------------------------------------------------------ observation

    @check_if_not_connected
    def get_observation(self) -> dict[str, Any]:
        self._check_stops()
        q = self._call("receive", "getActualQ")
        obs: dict[str, Any] = {k: float(v) for k, v in zip(JOINT_KEYS, q)}
        obs[GRIPPER_STATE_KEY] = float(self._backend.gripper.closure())
        frame = self._backend.read_front()
        if frame is None:
            frame = self.cameras[CAMERA_NAME].read_latest() if CAMERA_NAME in self.cameras else None
        if frame is None:
            size = self.config.image_size
            frame = np.zeros((size, size, 3), np.uint8)  # no camera configured: state-only use
        obs[CAMERA_NAME] = fit_frame(frame, (self.config.image_size,) * 2, "center")
        return obs

    # ------------------------------------------------------------------------------------ action

    @check_if_not_connected
    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        self._check_stops()
        keys = set(action)
        ee = keys & set(EE_ACTION_KEYS)
        joints = keys & (set(JOINT_KEYS) | {GRIPPER_STATE_KEY})
        unknown = keys - ee - joints
        if unknown:
            raise ValueError(f"claw_ur5e: unknown action keys {sorted(unknown)}")
        if ee and joints:
            raise ValueError(
                f"claw_ur5e refuses a mixed action: {sorted(ee)} (end-effector velocity) with {sorted(joints)} "
                "(joint positions); send one form at a time."
            )
        if ee:
            return self._send_ee(action)
        return self._send_joints(action)

    def _send_ee(self, action: dict[str, Any]) -> dict[str, Any]:
        missing = set(EE_ACTION_KEYS) - set(action)
        if missing:
            raise ValueError(f"claw_ur5e: an end-effector action needs every key of {EE_ACTION_KEYS}, missing {sorted(missing)}")
        a = np.clip(np.array([float(action[k]) for k in EE_ACTION_KEYS]), -1.0, 1.0)
        velocity = a[:3] * self.config.ee_speed
        speed = float(np.linalg.norm(velocity))
        if speed > self.config.ee_speed_cap:
            velocity *= self.config.ee_speed_cap / speed
            a[:3] = velocity / self.config.ee_speed
        with self._cmd_lock:
            if self._mode != "ee":
                self._switch_mode("ee")
            self._velocity = velocity
            self._stamp = self._clock()
        self._backend.gripper.move((a[3] + 1.0) / 2.0)
        return {k: float(v) for k, v in zip(EE_ACTION_KEYS, a)}

    def _send_joints(self, action: dict[str, Any]) -> dict[str, Any]:
        sent: dict[str, Any] = {}
        if any(k in action for k in JOINT_KEYS):
            missing = set(JOINT_KEYS) - set(action)
            if missing:
                raise ValueError(f"claw_ur5e: a joint-position action needs all six joints, missing {sorted(missing)}")
            q_goal = np.array([float(action[k]) for k in JOINT_KEYS])
            with self._cmd_lock:
                if self._mode != "joint":
                    self._switch_mode("joint")
                self._q_goal = q_goal
                self._stamp = self._clock()
            sent.update({k: float(v) for k, v in zip(JOINT_KEYS, q_goal)})
        if GRIPPER_STATE_KEY in action:
            closure = min(max(float(action[GRIPPER_STATE_KEY]), 0.0), 1.0)
            self._backend.gripper.move(closure)
            sent[GRIPPER_STATE_KEY] = closure
        return sent

    def _switch_mode(self, mode: str) -> None:
        """Called with _cmd_lock held: servoL and servoJ do not mix without a servoStop between them."""
        self._stop_servo_quietly()
        if mode == "ee":
            pose = np.asarray(self._call("receive", "getActualTCPPose"), dtype=np.float64)
            self._target = np.clip(self._to_task(pose[:3]), self._low, self._high)
            self._velocity = np.zeros(3)
        else:
            self._q_target = np.asarray(self._call("receive", "getActualQ"), dtype=np.float64)
        logger.info("claw_ur5e: %s form", "end-effector velocity" if mode == "ee" else "joint-position")
        self._mode = mode

    # ------------------------------------------------------------------------------------ servo thread

    def _start_servo_thread(self) -> None:
        self._servo_stop.clear()
        self._servo_thread = threading.Thread(target=self._servo_loop, name="claw_ur5e-servo", daemon=True)
        self._servo_thread.start()

    def _servo_loop(self) -> None:
        period = 1.0 / self.config.resolved_servo_hz
        next_tick = time.monotonic()
        while not self._servo_stop.is_set():
            try:
                self.servo_tick(period)
            except RobotStoppedError:
                return
            except Exception as e:  # noqa: BLE001  (any failure stops the arm and is reported on the next call)
                self._fault = f"servo loop failure ({e})"
                logger.error("claw_ur5e: %s; the servo is stopped", self._fault)
                self._stop_servo_quietly()
                return
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))

    def servo_tick(self, dt: float) -> None:
        """One servo step of `dt` s (the thread calls it; tests call it directly with no thread)."""
        self._check_stops()
        with self._cmd_lock:
            fresh = self._clock() - self._stamp <= self.config.stale_after_s
            qd = np.abs(np.asarray(self._call("receive", "getActualQd"), dtype=np.float64))
            too_fast = bool(np.any(qd > self.config.joint_speed_cap))
            if too_fast:
                logger.warning("claw_ur5e: a joint moves at %.2f rad/s (> cap): the target holds", qd.max())
            if self._mode == "ee":
                self._tick_ee(dt, fresh and not too_fast)
            else:
                self._tick_joint(dt, fresh)
        self._call("control", "kickWatchdog")

    def _tick_ee(self, dt: float, advance: bool) -> None:
        tcp = self._to_task(np.asarray(self._call("receive", "getActualTCPPose"), dtype=np.float64)[:3])
        step = self._velocity * dt if advance else np.zeros(3)
        slack = self.config.tracking_slack
        # The sim's rule (claw_sim.env._apply_action): in the box, never more than the slack ahead of the
        # measured point. The box first, so the lead stays bounded even from outside the box (the two
        # clips commute whenever the measured point is inside it, as in the sim).
        target = np.clip(self._target + step, self._low, self._high)
        self._target = np.clip(target, tcp - slack, tcp + slack)
        cfg = self.config
        pose = [*self._to_base(self._target).tolist(), *self._tcp_rotvec.tolist()]
        self._call("control", "servoL", pose, 0.0, 0.0, dt, cfg.servo_lookahead_s, cfg.servo_gain)

    def _tick_joint(self, dt: float, fresh: bool) -> None:
        if fresh and self._q_goal is not None:
            limit = self.config.joint_speed_cap * dt
            self._q_target = self._q_target + np.clip(self._q_goal - self._q_target, -limit, limit)
        cfg = self.config
        self._call("control", "servoJ", self._q_target.tolist(), 0.0, 0.0, dt, cfg.servo_lookahead_s, cfg.servo_gain)

    # ------------------------------------------------------------------------------------ disconnect

    @check_if_not_connected
    def disconnect(self) -> None:
        self._shutdown()
        logger.info("%s disconnected", self)

    def _shutdown(self) -> None:
        """Stops the servo thread, then always servoStop and stopScript, whatever failed before; the
        backend's close disconnects its interfaces."""
        self._servo_stop.set()
        thread, self._servo_thread = self._servo_thread, None
        try:
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=2.0)
        finally:
            for iface, method in (("control", "servoStop"), ("control", "stopScript")):
                try:
                    self._call(iface, method)
                except Exception as e:  # noqa: BLE001  (keep going: the script must be stopped)
                    logger.warning("claw_ur5e: %s.%s at disconnect failed: %s", iface, method, e)
            for close in (self._backend.gripper.disconnect, *(c.disconnect for c in self.cameras.values()
                                                              if c.is_connected), self._backend.close):
                try:
                    close()
                except Exception as e:  # noqa: BLE001
                    logger.warning("claw_ur5e: closing at disconnect failed: %s", e)
            self._backend = None
