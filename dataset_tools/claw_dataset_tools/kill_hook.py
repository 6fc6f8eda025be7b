"""Test hook of the conversion engine: SIGKILL the process at a named moment (env CLAW_CONVERT_DEBUG_KILL)."""

from __future__ import annotations

import os
import signal
import sys

DEBUG_KILL_ENV = "CLAW_CONVERT_DEBUG_KILL"


def debug_kill(event: str, count: int) -> None:
    """SIGKILL this process at a named moment, e.g. CLAW_CONVERT_DEBUG_KILL=after_episodes=5.

    Events: after_episodes=N (N-th episode saved in this process, part still open),
    before_journal=K (K-th part finalized on disk but not yet journaled), before_report (after the
    merge, before the report is written).
    """
    spec = os.environ.get(DEBUG_KILL_ENV)
    if not spec:
        return
    name, _, value = spec.partition("=")
    if name == event and (not value or int(value) == count):
        sys.stdout.flush()
        sys.stderr.flush()
        os.kill(os.getpid(), signal.SIGKILL)
