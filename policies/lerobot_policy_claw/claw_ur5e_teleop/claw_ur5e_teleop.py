"""The `claw_ur5e` teleoperators: SpaceMouse, terminal keyboard and a scripted replay.

Each emits exactly the robot's end-effector action: `dx.vel, dy.vel, dz.vel` in [-1, 1] and
`gripper.vel` (-1 open, +1 closed), the simulator's action.
"""

from __future__ import annotations

import json
import os
import select
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_not_connected

from lerobot_policy_claw.claw_ur5e.config_claw_ur5e import EE_ACTION_KEYS
from lerobot_policy_claw.claw_ur5e_teleop.config_claw_ur5e_teleop import (
    ClawKeyboardConfig,
    ClawReplayConfig,
    ClawSpacemouseConfig,
)

OPEN, CLOSED = -1.0, 1.0


def to_action(move, grip: float) -> dict[str, float]:
    move = np.clip(np.asarray(move, dtype=np.float64), -1.0, 1.0)
    return {k: float(v) for k, v in zip(EE_ACTION_KEYS, (*move, float(np.clip(grip, -1.0, 1.0))))}


class _EETeleop(Teleoperator):
    """What the three share: the action features, no feedback, no calibration."""

    @property
    def action_features(self) -> dict:
        return {k: float for k in EE_ACTION_KEYS}

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        pass


# ----------------------------------------------------------------------------------------- SpaceMouse


HIDAPI_HINT = ("On Debian/Ubuntu: sudo apt install libhidapi-hidraw0 libhidapi-libusb0, and give your user "
               "read access to /dev/hidraw* (a udev rule).")


def spacemouse_move(state, cfg: ClawSpacemouseConfig) -> np.ndarray:
    """dx, dy, dz from one pyspacemouse state: axis map, signs, dead zone (rescaled so motion starts at 0)."""
    raw = np.array([float(getattr(state, axis)) for axis in cfg.axes]) * np.asarray(cfg.signs, dtype=np.float64)
    mag = np.abs(raw)
    out = np.where(mag < cfg.dead_zone, 0.0, np.sign(raw) * (mag - cfg.dead_zone) / (1.0 - cfg.dead_zone))
    return np.clip(cfg.scale * out, -1.0, 1.0)


class ClawSpacemouse(_EETeleop):
    config_class = ClawSpacemouseConfig
    name = "claw_spacemouse"

    def __init__(self, config: ClawSpacemouseConfig):
        super().__init__(config)
        self.config = config
        self._device = None
        self._grip = OPEN

    @property
    def is_connected(self) -> bool:
        return self._device is not None

    def connect(self, calibrate: bool = True) -> None:
        try:
            import pyspacemouse
        except ImportError as e:
            raise ImportError(
                f"claw_spacemouse needs pyspacemouse: pip install 'lerobot_policy_claw[spacemouse]' ({e})"
            ) from e
        except OSError as e:  # its hid binding (easyhid) loads libhidapi when imported
            raise OSError(f"claw_spacemouse: pyspacemouse cannot load libhidapi ({e}). {HIDAPI_HINT}") from e
        try:
            device = pyspacemouse.open()
        except OSError as e:
            raise OSError(f"claw_spacemouse: cannot open the HID device ({e}). {HIDAPI_HINT}") from e
        except RuntimeError as e:  # pyspacemouse 2: "No connected or supported devices found."
            raise ConnectionError(f"claw_spacemouse: no SpaceMouse found ({e}); is it plugged in?") from e
        if not device:
            raise ConnectionError("claw_spacemouse: no SpaceMouse found (is it plugged in and readable by you?)")
        # pyspacemouse 2 returns a device with read/close; 1.x returns True and reads at module level.
        self._device = device if hasattr(device, "read") else pyspacemouse

    @check_if_not_connected
    def get_action(self) -> dict[str, float]:
        state = self._device.read()
        buttons = list(getattr(state, "buttons", []) or [])
        if len(buttons) > self.config.close_button and buttons[self.config.close_button]:
            self._grip = CLOSED
        elif len(buttons) > self.config.open_button and buttons[self.config.open_button]:
            self._grip = OPEN
        return to_action(spacemouse_move(state, self.config), self._grip)

    def disconnect(self) -> None:
        if self._device is not None:
            try:
                self._device.close()
            finally:
                self._device = None


# ----------------------------------------------------------------------------------------- keyboard

KEY_AXES = {"w": (0, 1.0), "s": (0, -1.0), "a": (1, 1.0), "d": (1, -1.0), "r": (2, 1.0), "f": (2, -1.0)}


class KeyState:
    """Which axes move and until when, from key presses (terminals give presses, never releases)."""

    def __init__(self, speed: float, hold_s: float):
        self.speed, self.hold_s = speed, hold_s
        self.until = np.full(3, -np.inf)
        self.direction = np.zeros(3)
        self.grip = OPEN

    def press(self, key: str, now: float) -> None:
        key = key.lower()
        if key in KEY_AXES:
            axis, sign = KEY_AXES[key]
            self.direction[axis] = sign
            self.until[axis] = now + self.hold_s
        elif key == " ":
            self.until[:] = -np.inf
        elif key == "g":
            self.grip = CLOSED if self.grip == OPEN else OPEN

    def move(self, now: float) -> np.ndarray:
        return np.where(now <= self.until, self.speed * self.direction, 0.0)


class ClawKeyboard(_EETeleop):
    config_class = ClawKeyboardConfig
    name = "claw_keyboard"

    def __init__(self, config: ClawKeyboardConfig):
        super().__init__(config)
        self.config = config
        self.keys = KeyState(config.speed, config.key_hold_s)
        self._saved_tty = None
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        if not sys.stdin.isatty():
            raise ConnectionError("claw_keyboard reads keys from the terminal: run the command in one (not piped)")
        import termios
        import tty

        self._saved_tty = termios.tcgetattr(sys.stdin)
        tty.setcbreak(sys.stdin.fileno())  # keys arrive one by one, unechoed; Ctrl-C still works
        self._connected = True
        print("claw_keyboard: w/s ±x, a/d ±y, r/f ±z, space stop, g gripper", file=sys.stderr)

    @check_if_not_connected
    def get_action(self) -> dict[str, float]:
        now = time.monotonic()
        fd = sys.stdin.fileno()
        while select.select([fd], [], [], 0)[0]:  # unbuffered reads, so select sees every pending key
            for key in os.read(fd, 64).decode(errors="ignore"):
                self.keys.press(key, now)
        return to_action(self.keys.move(now), self.keys.grip)

    def disconnect(self) -> None:
        if self._saved_tty is not None:
            import termios

            termios.tcsetattr(sys.stdin, termios.TCSADRAIN, self._saved_tty)
            self._saved_tty = None
        self._connected = False


# ----------------------------------------------------------------------------------------- replay


def pattern_actions(pattern: str) -> np.ndarray:
    """Built-in action sequences: `square` (a 4-side loop at half speed, closing halfway), `still`."""
    if pattern == "still":
        return np.array([[0.0, 0.0, 0.0, OPEN]])
    side = 8
    rows = []
    for i, (dx, dy) in enumerate(((0.5, 0.0), (0.0, 0.5), (-0.5, 0.0), (0.0, -0.5))):
        rows += [[dx, dy, 0.0, OPEN if i < 2 else CLOSED]] * side
    return np.array(rows)


def load_actions(path: str) -> np.ndarray:
    p = Path(path)
    rows = np.load(p) if p.suffix == ".npy" else np.asarray(json.loads(p.read_text()), dtype=np.float64)
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != 4:
        raise ValueError(f"--teleop.actions_path={path}: expected rows of [dx, dy, dz, grip], got shape {rows.shape}")
    return rows


class ClawReplay(_EETeleop):
    """Scripted teleoperator for tests and dry runs: one row per call, then still (keeping the grip)."""

    config_class = ClawReplayConfig
    name = "claw_replay"

    def __init__(self, config: ClawReplayConfig):
        super().__init__(config)
        self.config = config
        self._rows: np.ndarray | None = None
        self._index = 0
        self._lock = threading.Lock()

    @property
    def is_connected(self) -> bool:
        return self._rows is not None

    def connect(self, calibrate: bool = True) -> None:
        cfg = self.config
        self._rows = load_actions(cfg.actions_path) if cfg.actions_path else pattern_actions(cfg.pattern)
        self._index = 0

    @check_if_not_connected
    def get_action(self) -> dict[str, float]:
        with self._lock:
            n = len(self._rows)
            if self._index < n or self.config.loop:
                row = self._rows[self._index % n]
            else:
                row = np.array([0.0, 0.0, 0.0, self._rows[-1, 3]])
            self._index += 1
        return to_action(row[:3], row[3])

    def disconnect(self) -> None:
        self._rows = None
