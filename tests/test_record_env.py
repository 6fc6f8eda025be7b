"""claw-record-env: each benchmark writes a valid LeRobotDataset (a few frames each), modes, resume, errors."""

import json
import shutil

import numpy as np
import pytest
from conftest import killed_while_deleting

from claw_sim.benchmarks import ENVS
from claw_sim.benchmarks import record_env as rec

CAMERA = "observation.images.front"


def _load(root, repo_id):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root, video_backend="pyav")


@pytest.mark.parametrize("env", sorted(ENVS))
def test_each_env_writes_an_image_only_training_dataset(env, tmp_path):
    root = tmp_path / env
    cfg = rec.RecordEnvConfig(env=env, episodes=1, max_steps=6, repo_id=f"local/{env}", root=root)
    summary = rec.record(cfg)
    ds = _load(root, f"local/{env}")
    (ep,) = summary["episodes"]
    assert ds.num_episodes == 1 and len(ds) == ep["steps"] and 1 <= ep["steps"] <= 6
    assert "action" not in ds.meta.features and ds.meta.camera_keys == [CAMERA]
    item = ds[len(ds) - 1]
    assert tuple(item[CAMERA].shape) == (3, 64, 64) and float(item[CAMERA].std()) > 0
    assert item["task"] == ep["task"] and ds.meta.fps == summary["fps"]
    assert json.loads((root / "meta" / "claw_record_env.json").read_text())["episodes"][0]["seed"] == 0


@pytest.mark.parametrize("env", ["crafter", "ogbench_scene"])
def test_lookup_mode_keeps_the_true_action(env, tmp_path):
    from claw_sim.benchmarks import make_recorder

    root = tmp_path / env
    cfg = rec.RecordEnvConfig(env=env, mode="lookup", episodes=1, seed=3, max_steps=5, repo_id="local/lookup", root=root)
    rec.record(cfg)
    ds = _load(root, "local/lookup")
    spec = ds.meta.features["action"]
    recorder = make_recorder(env)
    assert spec["dtype"] == recorder.action_feature["dtype"]
    assert tuple(spec["shape"]) == recorder.action_feature["shape"]
    stored = np.stack([ds[i]["action"].numpy() for i in range(len(ds))]).reshape(len(ds), -1)
    replayed = []
    recorder.episode(3, 5, lambda image, action: replayed.append(action))
    recorder.close()
    np.testing.assert_allclose(stored, np.stack(replayed).reshape(len(ds), -1), atol=1e-6)


def test_crafter_single_wood_ends_on_the_first_wood():
    from claw_sim.benchmarks import make_recorder

    recorder = make_recorder("crafter", task="single_wood")
    frames = []
    out = recorder.episode(0, 200, lambda image, action: frames.append(action))
    assert out["success"] and out["wood"] == 1 and out["steps"] == out["first_wood_step"] == len(frames)


def test_interrupted_recording_resumes_without_duplicates(tmp_path, monkeypatch):
    cfg = rec.RecordEnvConfig(env="procgen_climber", episodes=3, part_size=2, max_steps=4, repo_id="local/r", root=tmp_path / "ds")
    calls = []
    make = rec.make_recorder

    def counting_recorder(die_at=None):
        def factory(name, **kwargs):
            recorder = make(name, **kwargs)
            episode = recorder.episode

            def wrapped(seed, max_steps, on_frame):
                calls.append(seed)
                if len(calls) == die_at:
                    raise KeyboardInterrupt
                return episode(seed, max_steps, on_frame)

            recorder.episode = wrapped
            return recorder

        return factory

    monkeypatch.setattr(rec, "make_recorder", counting_recorder(die_at=3))
    with pytest.raises(KeyboardInterrupt):
        rec.record(cfg)
    parts = tmp_path / "ds.parts"
    assert (parts / "part-0000" / "claw_record_env.json").exists() and (parts / "part-0001.tmp").exists()
    assert not (tmp_path / "ds").exists()

    monkeypatch.setattr(rec, "make_recorder", counting_recorder())
    summary = rec.record(cfg)
    assert calls == [0, 1, 2, 2], "the rerun keeps part 0 (seeds 0, 1) and records only seed 2"
    assert [ep["seed"] for ep in summary["episodes"]] == [0, 1, 2]
    ds = _load(tmp_path / "ds", "local/r")
    assert ds.num_episodes == 3 and len(ds) == sum(ep["steps"] for ep in summary["episodes"])
    assert not parts.exists()
    assert rec.record(cfg)["episodes"] == summary["episodes"] and calls == [0, 1, 2, 2], "complete: a no-op"


def test_kill_while_deleting_the_parts_is_finished_by_the_rerun(tmp_path, monkeypatch):
    """Killed after the aggregation and its record, while the parts were deleted (part 0 already
    gone): the rerun only finishes deleting them and keeps the complete dataset."""
    cfg = rec.RecordEnvConfig(
        env="procgen_climber", episodes=2, part_size=1, max_steps=4, repo_id="local/c", root=tmp_path / "ds"
    )
    parts = tmp_path / "ds.parts"
    with monkeypatch.context() as patch:
        patch.setattr(shutil, "rmtree", killed_while_deleting(parts))
        with pytest.raises(KeyboardInterrupt):
            rec.record(cfg)
    assert (tmp_path / "ds" / "meta" / "claw_record_env.json").exists() and (parts / "part-0001").exists()

    monkeypatch.setattr(rec, "make_recorder", lambda *a, **kw: pytest.fail("nothing is recorded again"))
    summary = rec.record(cfg)
    assert not parts.exists()
    assert [ep["seed"] for ep in summary["episodes"]] == [0, 1]
    ds = _load(tmp_path / "ds", "local/c")
    assert ds.num_episodes == 2 and len(ds) == sum(ep["steps"] for ep in summary["episodes"])


def test_bad_env_name_is_a_clear_error(tmp_path, monkeypatch, capsys):
    with pytest.raises(ValueError, match="ogbench_scene"):
        rec.record(rec.RecordEnvConfig(env="atari", root=tmp_path / "x"))
    monkeypatch.setattr("sys.argv", ["claw-record-env", "--env=atari", f"--root={tmp_path / 'x'}"])
    assert rec._main() == 2
    err = capsys.readouterr().err
    assert "claw-record-env: error: --env='atari' is not a known benchmark" in err and "procgen_ninja" in err
    monkeypatch.setattr("sys.argv", ["claw-record-env", "--env=crafter", "--task=open_drawer", f"--root={tmp_path / 'y'}"])
    assert rec._main() == 2 and "greedy_wood" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y.parts").exists()


def test_ogbench_task_filter_gives_an_unlocked_drawer_target():
    from claw_sim.benchmarks import make_recorder

    recorder = make_recorder("ogbench_scene", task="open_drawer")
    try:
        out = recorder.episode(1, 2, lambda image, action: None)
        u = recorder.env.unwrapped
        assert out["task"] == "open drawer" and u._target_task == "drawer" and u._cur_button_states[0] == 1
    finally:
        recorder.close()
