"""`--robot.backend=sim`: the RTDE-shaped interface of `claw_ur5e` on the project's MuJoCo UR5e.

It reuses `ClawTabletopEnv`'s scene, its differential IK to the pinch point (gripper down, yaw fixed)
and its front camera, so a `servoL` to a pinch-point target moves the arm exactly as `env.step` does.
Physics advances only inside `servoL` / `servoJ`, by their `time` argument: the servo thread's clock
is the simulation's. mujoco is imported when the backend is built, never by the plugin at start-up.
"""

from __future__ import annotations

import threading

import numpy as np

from lerobot_policy_claw.claw_ur5e.rtde_backend import ROBOT_MODE_RUNNING, SAFETY_NORMAL_BIT


def _rotvec(mat: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a 3x3 rotation (UR's TCP orientation format)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(mat.reshape(3, 3)).as_rotvec()


class SimGripper:
    """The scene's 2F-85 with the Robotiq client's interface (closure in [0, 1])."""

    def __init__(self, sim: SimUR5e):
        self._sim = sim

    def connect(self) -> None:
        pass

    def move(self, closure: float) -> None:
        env = self._sim.env
        with self._sim.lock:
            env.data.ctrl[env._grip_act] = 255.0 * min(max(float(closure), 0.0), 1.0)

    def closure(self) -> float:
        with self._sim.lock:
            return self._sim.env.closure

    def disconnect(self) -> None:
        pass


class SimUR5e:
    """Both `control` and `receive`; the flags below let tests raise a stop or dim the pendant slider."""

    def __init__(self, task: str = "push_duck", layout: str = "wide", seed: int = 0, image_size: int = 64,
                 gripper: str = "robotiq"):
        from claw_sim.env import ClawTabletopEnv
        from lerobot_policy_claw.claw_ur5e.gripper import NoGripper

        self.env = ClawTabletopEnv(task=task, image_size=image_size, layout=layout)
        self.env.reset(seed=seed)
        self.lock = threading.Lock()  # physics and rendering; the servo thread and the caller share it
        self.protective_stopped = False
        self.emergency_stopped = False
        self.speed_scaling = 1.0
        self.script_running = True
        self.watchdog_hz: float | None = None
        self.calls: list[str] = []  # the control calls, for tests
        self.control = self.receive = self
        self.gripper = SimGripper(self) if gripper == "robotiq" else NoGripper()
        self._dt = float(self.env.model.opt.timestep)

    # --------------------------------------------------------------------------------- receive

    def getRobotMode(self) -> int:  # noqa: N802  (ur_rtde's names)
        return ROBOT_MODE_RUNNING

    def getSafetyStatusBits(self) -> int:  # noqa: N802
        stopped = self.protective_stopped or self.emergency_stopped
        return (1 << 2 if self.protective_stopped else 0) | (1 << 7 if self.emergency_stopped else 0) | (
            0 if stopped else SAFETY_NORMAL_BIT)

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        return self.protective_stopped

    def isEmergencyStopped(self) -> bool:  # noqa: N802
        return self.emergency_stopped

    def getSpeedScaling(self) -> float:  # noqa: N802
        return self.speed_scaling

    def getActualQ(self) -> list[float]:  # noqa: N802
        with self.lock:
            return self.env.data.qpos[self.env._arm_qadr].tolist()

    def getActualQd(self) -> list[float]:  # noqa: N802
        with self.lock:
            return self.env.data.qvel[self.env._arm_dadr].tolist()

    def getActualTCPPose(self) -> list[float]:  # noqa: N802
        env = self.env
        with self.lock:
            pos = env.data.site_xpos[env._pinch_site].copy()
            rot = env.data.site_xmat[env._pinch_site].copy()
        return [*pos.tolist(), *_rotvec(rot).tolist()]

    # --------------------------------------------------------------------------------- control

    def servoL(self, pose, speed, acceleration, time, lookahead_time, gain) -> bool:  # noqa: N802
        """Moves the pinch point toward `pose[:3]` for `time` s (orientation stays gripper-down)."""
        self._refuse_when_stopped("servoL")
        env = self.env
        with self.lock:
            target = np.asarray(pose[:3], dtype=np.float64)
            env.data.ctrl[env._arm_act] = env._arm_ik(target, env.data.qpos[env._arm_qadr])
            self._step(time)
        return True

    def servoJ(self, q, speed, acceleration, time, lookahead_time, gain) -> bool:  # noqa: N802
        self._refuse_when_stopped("servoJ")
        env = self.env
        with self.lock:
            env.data.ctrl[env._arm_act] = np.asarray(q, dtype=np.float64)
            self._step(time)
        return True

    def servoStop(self, a: float = 10.0) -> None:  # noqa: N802
        self.calls.append("servoStop")
        env = self.env
        with self.lock:  # hold where the arm is
            env.data.ctrl[env._arm_act] = env.data.qpos[env._arm_qadr]

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:  # noqa: N802
        self.watchdog_hz = float(min_frequency)
        return True

    def kickWatchdog(self) -> bool:  # noqa: N802
        return True

    def stopScript(self) -> None:  # noqa: N802
        self.calls.append("stopScript")
        self.script_running = False

    # --------------------------------------------------------------------------------- camera, helpers

    def read_front(self) -> np.ndarray:
        with self.lock:
            return self.env._render_camera("front")

    def close(self) -> None:
        with self.lock:
            self.env.close()

    def _step(self, seconds: float) -> None:
        import mujoco

        mujoco.mj_step(self.env.model, self.env.data, nstep=max(1, int(round(seconds / self._dt))))

    def _refuse_when_stopped(self, name: str) -> None:
        # Like the controller: a stopped arm ignores motion commands.
        if self.protective_stopped or self.emergency_stopped or not self.script_running:
            raise RuntimeError(f"{name}: the robot is stopped")
