"""Shared test set-up: offline, headless, and every cache inside the test's temporary folders."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

# Set before anything imports mujoco / huggingface_hub / lerobot.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
# Tiny test configs gain nothing from intra-op threads, and on a 2-core machine OpenMP spin-waits of
# several processes (pytest + a lerobot-train child + its encoder) made them 10-60x slower.
os.environ.setdefault("OMP_NUM_THREADS", "1")

VENV_BIN = Path(sys.executable).parent


def cli(name: str) -> str:
    """Absolute path of a console script installed next to the running interpreter."""
    path = VENV_BIN / name
    found = str(path) if path.exists() else shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"console script {name!r} not found next to {sys.executable}; reinstall with pip install -e .")
    return found


def run_cli(args: list[str], cwd: Path | None = None, timeout: float = 600, check: bool = True, env: dict | None = None):
    """Runs a console script (first item is its name) and returns the CompletedProcess.

    On failure the assertion message carries the tail of stdout/stderr, which is what one needs to
    debug a lerobot-train run.
    """
    full_env = {**os.environ, **(env or {})}
    proc = subprocess.run(
        [cli(args[0]), *args[1:]], cwd=cwd, env=full_env, capture_output=True, text=True, timeout=timeout
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{' '.join(args)} exited {proc.returncode}\n--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-6000:]}"
        )
    return proc


def kill_when(args: list[str], ready, log: Path, timeout: float = 600) -> None:
    """Starts the console script `args` (output to `log`) and SIGKILLs it as soon as `ready()` holds."""
    with open(log, "w") as out:
        proc = subprocess.Popen([cli(args[0]), *args[1:]], stdout=out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout
        while not ready():
            assert proc.poll() is None, f"{args[0]} ended before the kill point\n{log.read_text()[-4000:]}"
            assert time.monotonic() < deadline, f"{args[0]} never reached the kill point"
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=60) == -signal.SIGKILL


def killed_while_deleting(parts: Path):
    """A `shutil.rmtree` stand-in for a recorder killed while it deletes its parts folder `parts`
    after the aggregation: part-0000 goes, then KeyboardInterrupt. Other paths are deleted as usual."""
    rmtree = shutil.rmtree

    def fake_rmtree(path, *args, **kwargs):
        if Path(path) == parts:
            rmtree(parts / "part-0000")
            raise KeyboardInterrupt
        return rmtree(path, *args, **kwargs)

    return fake_rmtree


# The scheduling the worker started with. SVT-AV1 (LeRobot's default video encoder) and ur_rtde's
# constructors switch the calling thread to SCHED_FIFO 99 when run as root, and every later child of
# the worker would inherit it; test_ur5e_robot checks that claw_ur5e itself undoes ur_rtde's.
_START_SCHEDULING = (os.sched_getscheduler(0), os.sched_getparam(0)) if hasattr(os, "sched_getscheduler") else None


def _restore_scheduling() -> None:
    if _START_SCHEDULING is not None and (os.sched_getscheduler(0), os.sched_getparam(0)) != _START_SCHEDULING:
        os.sched_setscheduler(0, *_START_SCHEDULING)


@pytest.fixture(autouse=True)
def _no_realtime_priority():
    """No test, and no fixture set up after it, runs at a policy something before it left behind."""
    _restore_scheduling()  # a module fixture set up before this one may have encoded video
    yield
    _restore_scheduling()


@pytest.fixture(autouse=True)
def _isolated_caches(tmp_path_factory, monkeypatch):
    home = tmp_path_factory.getbasetemp() / "hf_home"
    monkeypatch.setenv("HF_HOME", str(home))
    monkeypatch.setenv("HF_LEROBOT_HOME", str(home / "lerobot"))


@pytest.fixture(scope="session")
def block_world_dataset(tmp_path_factory):
    """A tiny action-free block-world LeRobotDataset shared by the tests that only read it."""
    from claw_dataset_tools.synthetic import make_synthetic_dataset

    root = tmp_path_factory.mktemp("datasets") / "block_world"
    make_synthetic_dataset(root, repo_id="local/block_world", num_episodes=4, episode_length=24, seed=0)
    return "local/block_world", root


@pytest.fixture(scope="session")
def block_world_with_actions(tmp_path_factory):
    """The same world with `observation.state` and `action`: a stand-in for robot demos."""
    from claw_dataset_tools.synthetic import make_synthetic_dataset

    root = tmp_path_factory.mktemp("datasets") / "block_world_actions"
    make_synthetic_dataset(
        root, repo_id="local/block_world_actions", num_episodes=4, episode_length=24, with_state=True, with_actions=True, seed=1
    )
    return "local/block_world_actions", root
