"""Configs of the `claw_ur5e` teleoperators; light (no pyspacemouse, no terminal handling at import)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig

REPLAY_PATTERNS = ("square", "still")


@TeleoperatorConfig.register_subclass("claw_spacemouse")
@dataclass
class ClawSpacemouseConfig(TeleoperatorConfig):
    """A 3Dconnexion SpaceMouse through `pyspacemouse` (Debian: `apt install libhidapi-hidraw0`).

    `axes` names the SpaceMouse reading (x, y, z, roll, pitch, yaw) that drives dx, dy, dz; `signs`
    flips them; readings with |value| < `dead_zone` count as 0. The default suits an operator standing
    where the front camera looks from (facing the base: push away = -x, right = +y). The left button
    closes the gripper, the right one opens it (swap with `close_button` / `open_button`).
    """

    axes: list[str] = field(default_factory=lambda: ["y", "x", "z"])
    signs: list[float] = field(default_factory=lambda: [-1.0, 1.0, 1.0])
    dead_zone: float = 0.1
    scale: float = 1.0
    close_button: int = 0
    open_button: int = 1

    def __post_init__(self):
        valid = ("x", "y", "z", "roll", "pitch", "yaw")
        if len(self.axes) != 3 or any(a not in valid for a in self.axes):
            raise ValueError(f"--teleop.axes takes three of {valid}, got {self.axes}")
        if len(self.signs) != 3:
            raise ValueError("--teleop.signs takes three numbers (+1 or -1)")
        if not 0.0 <= self.dead_zone < 1.0:
            raise ValueError("--teleop.dead_zone must be in [0, 1)")


@TeleoperatorConfig.register_subclass("claw_keyboard")
@dataclass
class ClawKeyboardConfig(TeleoperatorConfig):
    """Keys read from the terminal (works over ssh, no display): w/s = ±x, a/d = ±y, r/f = ±z,
    space = stop, g = toggle the gripper. A key press moves for `key_hold_s` (longer than the
    terminal's auto-repeat delay, so a held key moves smoothly)."""

    speed: float = 0.5  # fraction of full scale per axis
    key_hold_s: float = 0.6


@TeleoperatorConfig.register_subclass("claw_replay")
@dataclass
class ClawReplayConfig(TeleoperatorConfig):
    """Replays actions `[dx, dy, dz, grip]` at one row per `get_action` call: from `actions_path`
    (.json list of rows or .npy (N, 4)) or a built-in `pattern`; then holds still (or `loop`s)."""

    actions_path: str | None = None
    pattern: str = "square"
    loop: bool = False

    def __post_init__(self):
        if self.actions_path is None and self.pattern not in REPLAY_PATTERNS:
            raise ValueError(f"--teleop.pattern={self.pattern!r}: choose one of {REPLAY_PATTERNS}")
