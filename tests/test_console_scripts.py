"""Every console script in pyproject.toml is installed and answers `--help` with exit status 0: the
entry point resolves to a module and a `main` that parses its flags."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def test_every_console_script_answers_help():
    assert len(SCRIPTS) >= 11
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    # All at once: each pays a LeRobot import, and the machine's cores share them.
    procs = {name: subprocess.Popen([str(bin_dir / name), "--help"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, env=env) for name in SCRIPTS}
    failed = {}
    for name, proc in procs.items():
        out, _ = proc.communicate(timeout=300)
        if proc.returncode != 0 or "usage" not in out.lower():
            failed[name] = (proc.returncode, out[-800:])
    assert not failed, failed
