"""Grippers of `claw_ur5e`: a Robotiq 2F through the URCap's socket (port 63352), or none.

The URCap speaks one ASCII line per request: `SET <VAR> <value>` answers `ack`, `GET <VAR>` answers
`<VAR> <value>`. ACT activates, GTO lets the fingers move, POS/SPE/FOR are 0-255 (POS 0 = open,
255 = closed), STA 3 means activated. Closure in [0, 1] is POS / 255, the sim's meaning.
"""

from __future__ import annotations

import socket
import threading
import time


class GripperError(RuntimeError):
    pass


class NoGripper:
    """`--robot.gripper=none`: commands are ignored and the closure reads 0 (open)."""

    def connect(self) -> None:
        pass

    def move(self, closure: float) -> None:
        pass

    def closure(self) -> float:
        return 0.0

    def disconnect(self) -> None:
        pass


class RobotiqGripper:
    """A small client of the Robotiq URCap socket; one lock, since the socket is one conversation."""

    def __init__(self, host: str, port: int = 63352, speed: int = 255, force: int = 100, timeout_s: float = 2.0):
        self.host, self.port = host, port
        self.speed, self.force = int(speed), int(force)
        self.timeout_s = timeout_s
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._last_pos: int | None = None

    def connect(self, activate_timeout_s: float = 5.0) -> None:
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as e:
            raise GripperError(
                f"No Robotiq gripper answered at {self.host}:{self.port} ({e}). Is the Robotiq URCap installed "
                "and the gripper activated on the pendant? Or run with --robot.gripper=none."
            ) from e
        if self._get("STA") != 3:
            self._set("ACT", 1)
            deadline = time.monotonic() + activate_timeout_s
            while self._get("STA") != 3:
                if time.monotonic() > deadline:
                    raise GripperError(f"the Robotiq gripper at {self.host} did not activate within {activate_timeout_s} s")
                time.sleep(0.05)
        self._set("GTO", 1)
        self._set("SPE", self.speed)
        self._set("FOR", self.force)

    def move(self, closure: float) -> None:
        pos = int(round(255 * min(max(float(closure), 0.0), 1.0)))
        if pos != self._last_pos:  # one socket round trip per change, not per frame
            self._set("POS", pos)
            self._last_pos = pos

    def closure(self) -> float:
        return self._get("POS") / 255.0

    def disconnect(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None

    def _request(self, line: str) -> str:
        if self._sock is None:
            raise GripperError("the Robotiq gripper is not connected")
        with self._lock:
            self._sock.sendall(f"{line}\n".encode())
            reply = b""
            while not reply.endswith(b"\n"):
                chunk = self._sock.recv(1024)
                if not chunk:
                    raise GripperError(f"the Robotiq URCap at {self.host}:{self.port} closed the connection")
                reply += chunk
        return reply.decode().strip()

    def _set(self, var: str, value: int) -> None:
        reply = self._request(f"SET {var} {int(value)}")
        if reply != "ack":
            raise GripperError(f"Robotiq SET {var} {value}: expected 'ack', got {reply!r}")

    def _get(self, var: str) -> int:
        reply = self._request(f"GET {var}")
        name, _, value = reply.partition(" ")
        if name != var or not value.strip().lstrip("-").isdigit():
            raise GripperError(f"Robotiq GET {var}: unexpected reply {reply!r}")
        return int(value)
