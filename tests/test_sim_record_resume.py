"""claw-sim-record's promises about failures and interruptions (docs/reference/sim.md, "Recording data").

- failed demos are skipped, listed in the record file and printed, also across a resume;
- `--max_attempts` exhausted is a clear error (exit 2, no traceback), and a rerun with more attempts
  keeps what was recorded;
- an interrupted aggregation (inside `aggregate_datasets`, or while deleting the parts afterwards) is
  finished by the rerun without losing or duplicating an episode;
- a real SIGKILL of the running command, then the same command again: the right episodes, once each,
  in order, every stored action the one its seed replays.

The successes / failures of the in-process tests come from the real scripted teleoperator cut to a
few steps, with the outcome chosen per seed (`_scripted`), so they cost a few env steps each.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import cli, killed_while_deleting

STEPS = 4  # env steps per scripted demo


def _scripted(monkeypatch, succeeds, calls: list[int]):
    """Demos of STEPS real teleop steps whose success is `succeeds(seed)`; `calls` gets every seed tried."""
    from claw_sim import teleop

    original = teleop.run_episode

    def run_episode(env, seed, max_steps=None, on_step=None):
        calls.append(seed)
        result = original(env, seed, max_steps=STEPS, on_step=on_step)
        return {**result, "success": bool(succeeds(seed))}

    monkeypatch.setattr(teleop, "run_episode", run_episode)


def _check_dataset(repo_id: str, root: Path, seeds: list[int]) -> dict:
    """The finished dataset holds exactly `seeds`' episodes, in order, STEPS frames each, parts gone."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    record = json.loads((root / "meta" / "claw_sim_record.json").read_text())
    assert [ep["seed"] for ep in record["episodes"]] == seeds
    assert [ep["episode_index"] for ep in record["episodes"]] == list(range(len(seeds)))
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    assert ds.num_episodes == len(seeds) and len(ds) == STEPS * len(seeds)
    expected = [i for i in range(len(seeds)) for _ in range(STEPS)]
    assert [int(i) for i in ds.hf_dataset["episode_index"]] == expected
    assert not root.with_name(root.name + ".parts").exists()
    return record


def _config(tmp_path: Path, **kw):
    from claw_sim import record as rec

    defaults = {"task": "push_duck", "repo_id": "local/rec", "root": tmp_path / "ds", "part_size": 1}
    return rec.RecordConfig(**{**defaults, **kw})


def test_failed_demos_are_skipped_listed_and_printed_also_after_a_resume(tmp_path, monkeypatch, capsys):
    from claw_sim import record as rec

    calls: list[int] = []
    _scripted(monkeypatch, lambda seed: seed not in (1, 2), calls)
    cfg = _config(tmp_path, episodes=3)
    original = rec._record_episode

    def killed_at_seed_4(env, c, seed):
        if seed == 4:
            raise KeyboardInterrupt
        return original(env, c, seed)

    monkeypatch.setattr(rec, "_record_episode", killed_at_seed_4)
    with pytest.raises(KeyboardInterrupt):
        rec.record(cfg)
    assert calls == [0, 1, 2, 3]  # seed 0 in part 0; seeds 1, 2 failed, 3 kept: part 1; killed in part 2
    monkeypatch.setattr(rec, "_record_episode", original)
    calls.clear()
    summary = rec.record(cfg)
    assert calls == [4], "the rerun goes on after the last finished part"
    record = _check_dataset("local/rec", cfg.root, [0, 3, 4])
    assert record["skipped_seeds"] == summary["skipped_seeds"] == [1, 2]  # the failures before the kill
    assert record["attempts"] == 5
    assert all(ep["success"] and ep["steps"] == STEPS for ep in record["episodes"])
    assert "skipped seeds (failed demos): [1, 2]" in capsys.readouterr().out


def test_max_attempts_exhausted_is_a_clear_error_through_the_cli(tmp_path):
    """Real failures: 2 teleop steps cannot push the duck; 3 seeds for 2 demos."""
    root = tmp_path / "never"
    proc = subprocess.run(
        [cli("claw-sim-record"), "--task=push_duck", "--episodes=2", "--max_steps=2", "--max_attempts=3",
         "--repo_id=local/never", f"--root={root}"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-3000:]
    message = (
        "claw-sim-record: error: only 0 of 2 demos succeeded in 3 seeds; "
        "raise --max_attempts or pass --keep_failed=true"
    )
    assert message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert not root.exists()  # no half dataset where the user asked for one


def test_max_attempts_keeps_the_recorded_part_and_a_rerun_with_more_attempts_finishes(tmp_path, monkeypatch):
    from claw_sim import record as rec

    calls: list[int] = []
    _scripted(monkeypatch, lambda seed: seed in (0, 3), calls)
    with pytest.raises(RuntimeError, match=r"only 1 of 2 demos succeeded in 3 seeds; raise --max_attempts"):
        rec.record(_config(tmp_path, episodes=2, max_attempts=3))
    assert calls == [0, 1, 2] and not (tmp_path / "ds").exists()
    calls.clear()
    summary = rec.record(_config(tmp_path, episodes=2, max_attempts=4))
    assert calls == [1, 2, 3], "seed 0's part is kept; the unlisted failures are tried again"
    record = _check_dataset("local/rec", tmp_path / "ds", [0, 3])
    assert summary["skipped_seeds"] == record["skipped_seeds"] == [1, 2]


@pytest.mark.parametrize("where", ["aggregate", "cleanup"])
def test_interrupted_aggregation_is_finished_by_the_rerun(where, tmp_path, monkeypatch):
    """Interrupted inside `aggregate_datasets` (half a dataset at <root>), or while the parts are being
    deleted after it (the record written, part 0 already gone): the rerun records nothing and ends with
    every episode once."""
    import lerobot.datasets.aggregate as aggregate

    from claw_sim import record as rec

    calls: list[int] = []
    _scripted(monkeypatch, lambda seed: True, calls)
    cfg = _config(tmp_path, episodes=3)
    parts = tmp_path / "ds.parts"
    with monkeypatch.context() as patch:
        if where == "aggregate":
            original = aggregate.aggregate_datasets

            def half_aggregation(*args, **kwargs):
                original(*args, **kwargs)
                shutil.rmtree(cfg.root / "meta")  # as if killed before the metadata was written
                raise KeyboardInterrupt

            patch.setattr(aggregate, "aggregate_datasets", half_aggregation)
        else:
            patch.setattr(shutil, "rmtree", killed_while_deleting(parts))
        with pytest.raises(KeyboardInterrupt):
            rec.record(cfg)
    assert calls == [0, 1, 2] and cfg.root.exists() and parts.exists()

    calls.clear()
    summary = rec.record(cfg)
    assert calls == [], "nothing is recorded again"
    _check_dataset("local/rec", cfg.root, [0, 1, 2])
    assert [ep["seed"] for ep in summary["episodes"]] == [0, 1, 2]


def test_sigkill_mid_recording_then_rerun_gives_every_episode_once(tmp_path):
    """A real kill of the command while part 1 is being written, then the same command again."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from claw_sim.env import ClawTabletopEnv
    from claw_sim.teleop import run_play

    seed, episodes, play_steps = 500, 3, 8
    root = tmp_path / "play"
    parts = tmp_path / "play.parts"
    argv = [cli("claw-sim-record"), "--mode=play", "--record_actions=true", f"--episodes={episodes}",
            f"--play_steps={play_steps}", f"--seed={seed}", "--part_size=1", "--repo_id=local/killed",
            f"--root={root}"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    try:
        while not (parts / "part-0001.tmp").exists():
            assert proc.poll() is None, "the recording ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    finished = sorted(p.name for p in parts.glob("part-*") if not p.name.endswith(".tmp"))
    assert "part-0000" in finished and len(finished) < episodes and not root.exists()

    rerun = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    record = json.loads((root / "meta" / "claw_sim_record.json").read_text())
    assert [ep["seed"] for ep in record["episodes"]] == [seed + i for i in range(episodes)]
    assert not parts.exists()
    ds = LeRobotDataset("local/killed", root=root, video_backend="pyav")
    assert ds.num_episodes == episodes and len(ds) == episodes * play_steps
    # Every episode's actions are its seed's, in order: nothing duplicated, lost or shifted.
    stored = np.stack([np.asarray(a) for a in ds.hf_dataset["action"]])
    env = ClawTabletopEnv("push_duck")
    replayed = []
    for i in range(episodes):
        run_play(env, seed + i, play_steps, on_step=lambda obs, a: replayed.append(np.asarray(a, np.float32)))
    env.close()
    assert np.array_equal(stored, np.stack(replayed))
