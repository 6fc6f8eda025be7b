"""`RobotConfig` of `claw_ur5e`: a UR5e + Robotiq 2F driven like the simulator's arm.

Light on purpose (no ur_rtde, no mujoco, no cv2): the plugin imports it in every lerobot CLI.

The action is the simulator's (claw_sim.env): end-effector velocity along the task frame's x (away
from the base), y (to its left) and z (up), each in [-1, 1] of `ee_speed` m/s, plus the absolute
grip command (-1 open, +1 closed). The observation is the sim's state (6 joint angles in rad +
gripper closure in [0, 1]) and the `front` camera at `image_size` px.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots.config import RobotConfig

JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
JOINT_KEYS = tuple(f"{j}.pos" for j in JOINT_NAMES)
GRIPPER_STATE_KEY = "gripper.pos"
# `.vel`, not `.pos`: LeRobot's rollout keeps only `.pos` / `.vel` action keys, and `gripper.pos` is
# the joint-position form's key (the closure in [0, 1] that the return-home step sends back).
EE_ACTION_KEYS = ("dx.vel", "dy.vel", "dz.vel", "gripper.vel")
CAMERA_NAME = "front"
BACKENDS = ("rtde", "sim")
GRIPPERS = ("robotiq", "none")

# The simulator's pinch-point box (claw_sim.env.WORKSPACE) and full-scale speed (MAX_DELTA at 10 Hz).
SIM_WORKSPACE_LOW = (0.2, -0.36, 0.012)
SIM_WORKSPACE_HIGH = (0.7, 0.36, 0.35)
SIM_EE_SPEED = 0.3


@RobotConfig.register_subclass("claw_ur5e")
@dataclass
class ClawUR5eConfig(RobotConfig):
    """Every limit is on by default; nothing a stop latches is ever cleared without a reconnect.

    Args:
        backend: `rtde` (the real arm through ur_rtde) or `sim` (the MuJoCo tabletop, same interface).
        robot_ip: the controller's address (rtde only).
        gripper: `robotiq` (2F-85/140 through the URCap socket; in sim the scene's 2F-85) or `none`.
        cameras: LeRobot camera configs; the one named `front` is centre-cropped and resized to
            `image_size` (rtde only: the sim renders its own front camera).
        ee_speed: m/s of the task-frame velocity at |action| = 1 on one axis (the sim's 3 cm per 10 Hz step).
        ee_speed_cap: m/s cap on the norm of the commanded velocity.
        joint_speed_cap: rad/s; the target stops advancing while a joint moves faster, and the
            joint-position form moves no joint faster.
        workspace_low / workspace_high: the pinch-point box in the task frame (default: the sim's).
        tracking_slack: m; the commanded point never leads the measured one by more (the sim's).
        task_frame_origin / task_frame_yaw_deg: where the task frame sits in the robot's base frame
            (p_base = origin + Rz(yaw) p_task); the default is the sim's (task frame = base frame).
        servo_hz: the servo thread's rate; None = 125 (rtde, CB3 and e-Series) or 50 (sim).
        stale_after_s: a command older than this is treated as zero velocity (the arm holds).
        min_speed_slider: warn at connect when the pendant's speed scaling is below it.
    """

    backend: str = "rtde"
    robot_ip: str = "192.168.1.10"
    gripper: str = "robotiq"
    gripper_port: int = 63352
    gripper_speed: int = 255  # Robotiq SPE, 0-255
    gripper_force: int = 100  # Robotiq FOR, 0-255
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    image_size: int = 64

    ee_speed: float = SIM_EE_SPEED
    ee_speed_cap: float = SIM_EE_SPEED
    joint_speed_cap: float = 1.0
    workspace_low: list[float] = field(default_factory=lambda: list(SIM_WORKSPACE_LOW))
    workspace_high: list[float] = field(default_factory=lambda: list(SIM_WORKSPACE_HIGH))
    tracking_slack: float = 0.05
    task_frame_origin: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    task_frame_yaw_deg: float = 0.0

    servo_hz: float | None = None
    servo_lookahead_s: float = 0.1  # ur_rtde servoL/servoJ lookahead_time, 0.03-0.2
    servo_gain: float = 300.0  # ur_rtde servoL/servoJ gain, 100-2000
    stale_after_s: float = 0.3
    watchdog_hz: float = 10.0  # the UR script stops the arm if the servo thread misses this rate
    min_speed_slider: float = 1.0

    # --robot.backend=sim only: the tabletop task and layout seed the scene starts from.
    sim_task: str = "push_duck"
    sim_layout: str = "wide"
    sim_seed: int = 0

    def __post_init__(self):
        super().__post_init__()
        if self.backend not in BACKENDS:
            raise ValueError(f"--robot.backend={self.backend!r}: choose one of {BACKENDS}")
        if self.gripper not in GRIPPERS:
            raise ValueError(f"--robot.gripper={self.gripper!r}: choose one of {GRIPPERS}")
        if self.backend == "rtde" and self.cameras and CAMERA_NAME not in self.cameras:
            raise ValueError(f"--robot.cameras needs a camera named {CAMERA_NAME!r}, got {sorted(self.cameras)}")
        for name in ("workspace_low", "workspace_high", "task_frame_origin"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"--robot.{name} takes 3 numbers (x, y, z in metres)")
        if any(lo >= hi for lo, hi in zip(self.workspace_low, self.workspace_high)):
            raise ValueError("--robot.workspace_low must be below --robot.workspace_high on every axis")
        for name in ("ee_speed", "ee_speed_cap", "joint_speed_cap", "stale_after_s", "tracking_slack"):
            if getattr(self, name) <= 0:
                raise ValueError(f"--robot.{name} must be positive: a limit cannot be switched off")

    @property
    def resolved_servo_hz(self) -> float:
        if self.servo_hz is not None:
            return float(self.servo_hz)
        return 125.0 if self.backend == "rtde" else 50.0
