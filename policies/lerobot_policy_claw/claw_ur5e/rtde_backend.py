"""The real UR5e through ur_rtde 1.6.5 (an optional extra: `pip install 'lerobot_policy_claw[ur]'`).

ur_rtde is imported in `connect` only, so the plugin, its tests and `--robot.backend=sim` never need it.
The robot wraps every call into these interfaces in one lock (the control interface is not thread-safe).
"""

from __future__ import annotations

import contextlib
import os

from lerobot_policy_claw.claw_ur5e.gripper import NoGripper, RobotiqGripper

INSTALL_HINT = "pip install 'lerobot_policy_claw[ur]'"
ROBOT_MODE_RUNNING = 7  # getRobotMode(): 7 = running (power on, brakes released)
SAFETY_NORMAL_BIT = 1 << 0  # getSafetyStatusBits(): normal mode
# getSafetyStatusBits(): reduced (1) is allowed; protective (2) ... stopped due to safety (10) are not.
SAFETY_STOP_BITS = sum(1 << b for b in range(2, 11))
# What claw_ur5e calls on each interface (tests check they exist when ur_rtde is installed).
RECEIVE_METHODS = (
    "getActualQ", "getActualQd", "getActualTCPPose", "isProtectiveStopped", "isEmergencyStopped",
    "getSafetyStatusBits", "getSpeedScaling", "getRobotMode", "disconnect",
)
CONTROL_METHODS = ("servoL", "servoJ", "servoStop", "setWatchdog", "kickWatchdog", "stopScript", "disconnect")


def import_rtde():
    """(rtde_control, rtde_receive), or an ImportError that says how to install them."""
    try:
        import rtde_control
        import rtde_receive
    except ImportError as e:
        raise ImportError(f"--robot.backend=rtde needs ur_rtde: {INSTALL_HINT} ({e})") from e
    return rtde_control, rtde_receive


@contextlib.contextmanager
def keep_scheduling():
    """ur_rtde's interface constructors switch the *calling* thread to SCHED_FIFO at the top priority
    (seen with 1.6.5, even when the connection fails). That thread is LeRobot's main loop, and every
    thread and process it starts later would inherit real-time priority and could starve the machine;
    so the caller's policy is put back. ur_rtde's own threads keep theirs."""
    if not hasattr(os, "sched_getscheduler"):  # not Linux
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        yield
    finally:
        if os.sched_getscheduler(0) != policy or os.sched_getparam(0) != param:
            os.sched_setscheduler(0, policy, param)


class RTDEBackend:
    """`control` and `receive` of one controller, and the Robotiq URCap gripper on the same address."""

    def __init__(self, robot_ip: str, gripper: str = "robotiq", gripper_port: int = 63352,
                 gripper_speed: int = 255, gripper_force: int = 100):
        rtde_control, rtde_receive = import_rtde()
        self.receive = self.control = None
        try:
            # Receive first: it fails fast on a wrong address; control then uploads its script.
            with keep_scheduling():
                self.receive = rtde_receive.RTDEReceiveInterface(robot_ip)
        except Exception as e:  # ur_rtde raises RuntimeError on a dead address
            raise ConnectionError(
                f"No UR controller answered RTDE at {robot_ip} ({e}). Check --robot.robot_ip against the "
                "pendant (Settings > System > Network) and that the controller is on the same network."
            ) from e
        try:
            with keep_scheduling():
                self.control = rtde_control.RTDEControlInterface(robot_ip)
        except Exception as e:
            self.close()
            raise ConnectionError(
                f"The UR controller at {robot_ip} answers but refused the RTDE control script ({e}). Check on the "
                "pendant that the arm is powered on with brakes released, not stopped, in Remote Control mode "
                "(e-Series), and that no other program (another ur_rtde client, a running URCap program) holds it."
            ) from e
        if gripper == "robotiq":
            self.gripper = RobotiqGripper(robot_ip, gripper_port, gripper_speed, gripper_force)
        else:
            self.gripper = NoGripper()

    def read_front(self):
        return None  # the real front camera is one of LeRobot's cameras (--robot.cameras)

    def close(self) -> None:
        for name in ("control", "receive"):
            iface = getattr(self, name, None)
            if iface is not None:
                try:
                    iface.disconnect()
                except Exception:  # noqa: BLE001  (closing what may never have opened)
                    pass
                setattr(self, name, None)
