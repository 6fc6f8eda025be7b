"""claw-sim-record end to end: demos that load and train ACT, lerobot-eval on claw_ur5, resumable
recording, and image-only play from both embodiments with identical features."""

import json

import pytest
from conftest import run_cli

TINY_ACT = [
    "--policy.type=act", "--policy.dim_model=32", "--policy.dim_feedforward=64", "--policy.n_heads=2",
    "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.n_vae_encoder_layers=1",
    "--policy.chunk_size=4", "--policy.n_action_steps=4", "--policy.pretrained_backbone_weights=null",
    "--policy.push_to_hub=false", "--policy.device=cpu",
]


FIRST_SEED = 3  # not 0: a replay that ignored the record's seeds would not find these episodes


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim") / "push_duck"
    run_cli(["claw-sim-record", "--task=push_duck", "--episodes=2", "--part_size=1", "--repo_id=local/push_duck",
             f"--root={root}", f"--seed={FIRST_SEED}"], timeout=300)
    return "local/push_duck", root


def test_demos_load_with_lerobot_dataset(demos):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from claw_sim.tasks import TASKS

    repo_id, root = demos
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    assert ds.num_episodes == 2
    assert {"observation.images.front", "observation.state", "action"} <= set(ds.features)
    item = ds[len(ds) - 1]
    assert tuple(item["observation.images.front"].shape) == (3, 64, 64)
    assert tuple(item["observation.state"].shape) == (7,) and tuple(item["action"].shape) == (4,)
    assert item["task"] == TASKS["push_duck"].instruction
    record = json.loads((root / "meta" / "claw_sim_record.json").read_text())
    assert [ep["seed"] for ep in record["episodes"]] == [FIRST_SEED, FIRST_SEED + 1]
    assert all(ep["success"] for ep in record["episodes"])
    assert sum(ep["steps"] for ep in record["episodes"]) == len(ds)
    assert not root.with_name(root.name + ".parts").exists(), "parts are removed once aggregated"


def test_recorded_seed_replays_the_episode(demos):
    """The seed in the record reproduces the stored actions exactly."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from claw_sim.env import ClawTabletopEnv
    from claw_sim.teleop import run_episode

    repo_id, root = demos
    record = json.loads((root / "meta" / "claw_sim_record.json").read_text())
    for entry in record["episodes"]:
        ds = LeRobotDataset(repo_id, root=root, video_backend="pyav", episodes=[entry["episode_index"]])
        stored = np.stack([ds.hf_dataset[i]["action"] for i in range(len(ds.hf_dataset))])
        env = ClawTabletopEnv("push_duck")
        replayed = []
        result = run_episode(env, entry["seed"], on_step=lambda obs, a: replayed.append(a))  # noqa: B023  (called within this iteration)
        env.close()
        # Bit for bit (the dataset stores float32), step for step, with the same outcome.
        replayed = np.stack(replayed).astype(np.float32)
        assert replayed.shape == stored.shape == (entry["steps"], 4)
        assert np.array_equal(replayed, stored), np.abs(replayed - stored).max()
        assert result == {k: entry[k] for k in ("seed", "steps", "score", "success")}


@pytest.mark.slow
def test_act_trains_on_demos_and_lerobot_eval_scores_it(demos, tmp_path):
    repo_id, root = demos
    run_cli(["lerobot-train", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", "--dataset.video_backend=pyav",
             *TINY_ACT, "--wandb.enable=false", "--num_workers=0", "--steps=2", "--batch_size=2", "--save_freq=2",
             "--log_freq=1", f"--output_dir={tmp_path / 'train'}"], timeout=600)
    ckpt = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    assert (ckpt / "model.safetensors").exists()
    run_cli(["lerobot-eval", f"--policy.path={ckpt}", "--env.type=claw_ur5", "--env.task=push_and_cover_duck",
             "--env.episode_length=8", "--eval.n_episodes=2", "--eval.batch_size=2", "--eval.use_async_envs=false",
             "--policy.device=cpu", f"--output_dir={tmp_path / 'eval'}"], timeout=600)
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall, metrics = info["overall"], info["per_task"][0]["metrics"]
    # Each episode's sum of rewards is its progress score, a whole number of stages (0-3 for this
    # task), success means all 3; avg_sum_reward and pc_success are exactly their means.
    scores, successes = metrics["sum_rewards"], metrics["successes"]
    assert overall["n_episodes"] == len(scores) == len(successes) == 2
    assert all(s in (0.0, 1.0, 2.0, 3.0) for s in scores), scores
    assert successes == [s == 3.0 for s in scores], metrics
    assert overall["avg_sum_reward"] == sum(scores) / 2 and overall["pc_success"] == 100.0 * sum(successes) / 2


def test_interrupted_recording_resumes(tmp_path, monkeypatch):
    from claw_sim import record as rec

    cfg = rec.RecordConfig(task="cover_duck", episodes=2, part_size=1, repo_id="local/resume", root=tmp_path / "ds")
    calls = []
    original = rec._record_episode

    def dies_on_second_episode(env, c, seed):
        calls.append(seed)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(env, c, seed)

    monkeypatch.setattr(rec, "_record_episode", dies_on_second_episode)
    with pytest.raises(KeyboardInterrupt):
        rec.record(cfg)
    parts = tmp_path / "ds.parts"
    assert (parts / "part-0000" / "claw_sim_record.json").exists()
    assert (parts / "part-0001.tmp").exists() and not (tmp_path / "ds").exists()

    monkeypatch.setattr(rec, "_record_episode", lambda env, c, seed: (calls.append(seed), original(env, c, seed))[1])
    summary = rec.record(cfg)
    assert calls == [0, 1, 1], "the rerun keeps part 0 and records only seed 1"
    assert [ep["seed"] for ep in summary["episodes"]] == [0, 1]
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    assert LeRobotDataset("local/resume", root=tmp_path / "ds", video_backend="pyav").num_episodes == 2
    # A third run finds the dataset complete and leaves it alone.
    assert rec.record(cfg)["episodes"] == summary["episodes"]


def test_play_from_both_embodiments_is_image_only_and_mergeable(tmp_path):
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    roots = {}
    for embodiment in ("ur5e", "hand"):
        roots[embodiment] = tmp_path / f"play_{embodiment}"
        run_cli(["claw-sim-record", "--mode=play", f"--embodiment={embodiment}", "--episodes=1", "--play_steps=15",
                 f"--repo_id=local/play_{embodiment}", f"--root={roots[embodiment]}"], timeout=300)
    metas = {e: LeRobotDatasetMetadata(f"local/play_{e}", root=r) for e, r in roots.items()}
    assert metas["ur5e"].features == metas["hand"].features
    assert "observation.state" not in metas["ur5e"].features and "action" not in metas["ur5e"].features
    assert metas["ur5e"].camera_keys == ["observation.images.front"]
    assert metas["ur5e"].total_frames == metas["hand"].total_frames == 15
    merged = tmp_path / "play_all"
    aggregate_datasets(["local/play_ur5e", "local/play_hand"], "local/play_all", roots=list(roots.values()),
                       aggr_root=merged)
    ds = LeRobotDataset("local/play_all", root=merged, video_backend="pyav")
    assert ds.num_episodes == 2 and {ds[0]["task"], ds[len(ds) - 1]["task"]} == {"play ur5e", "play hand"}


def test_bad_flags_are_clear_errors(tmp_path):
    out = run_cli(["claw-sim-record", "--task=stack_blocks", f"--root={tmp_path / 'x'}"], check=False)
    assert out.returncode != 0 and "push_and_cover_duck" in out.stderr
    out = run_cli(["claw-sim-record", "--task=push_duck"], check=False)
    assert out.returncode != 0 and "--root is required" in out.stderr
    (tmp_path / "taken").mkdir()
    out = run_cli(["claw-sim-record", f"--root={tmp_path / 'taken'}"], check=False)
    assert out.returncode != 0 and "pick a new folder" in out.stderr
