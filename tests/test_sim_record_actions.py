"""`claw-sim-record --mode=play --record_actions=true`: play with its true actions and states (for
evaluation), the values the env received, the action-free default, and `claw` training that ignores
an `action` column."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import run_cli
from tiny_policies import TINY_CLAW_FLAGS, TINY_CLAW_KW

CAMERA = "observation.images.front"
PLAY_STEPS = 12
SEED = 700


@pytest.fixture(scope="module")
def play_with_actions(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim_actions") / "play_actions"
    run_cli(["claw-sim-record", "--mode=play", "--record_actions=true", "--episodes=2", f"--play_steps={PLAY_STEPS}",
             f"--seed={SEED}", "--part_size=1", "--repo_id=local/play_actions", f"--root={root}"],
            timeout=300)  # fmt: skip
    return "local/play_actions", root


def _column(ds, key: str, episode: int) -> np.ndarray:
    rows = [r for r in ds.hf_dataset if int(r["episode_index"]) == episode]
    return np.stack([np.asarray(r[key]) for r in sorted(rows, key=lambda r: int(r["frame_index"]))])


def test_play_with_actions_has_demo_features(play_with_actions):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from claw_sim.record import ACTION_NAMES, STATE_NAMES

    repo_id, root = play_with_actions
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    assert meta.features["action"]["shape"] == (4,) and meta.features["action"]["names"] == ACTION_NAMES
    assert meta.features["observation.state"]["names"] == STATE_NAMES["ur5e"]
    assert meta.camera_keys == [CAMERA] and meta.total_episodes == 2 and meta.total_frames == 2 * PLAY_STEPS
    record = json.loads((root / "meta" / "claw_sim_record.json").read_text())
    assert [ep["seed"] for ep in record["episodes"]] == [SEED, SEED + 1]


def test_recorded_actions_and_states_are_what_the_env_saw(play_with_actions):
    """Replaying each episode's seed reproduces every stored action (as passed to env.step) and the
    state of the observation it was chosen from."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from claw_sim.env import ClawTabletopEnv
    from claw_sim.teleop import run_play

    repo_id, root = play_with_actions
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    env = ClawTabletopEnv("push_duck")
    try:
        for episode, seed in enumerate((SEED, SEED + 1)):
            actions, states = [], []
            run_play(env, seed, PLAY_STEPS, on_step=lambda obs, a: (actions.append(a), states.append(obs["agent_pos"])))  # noqa: B023  (called within this iteration)
            assert np.allclose(_column(ds, "action", episode), np.stack(actions), atol=1e-6)
            assert np.allclose(_column(ds, "observation.state", episode), np.stack(states), atol=1e-6)
    finally:
        env.close()
    # Play moves the arm: the actions are not all zero.
    assert np.abs(_column(ds, "action", 0)[:, :3]).max() > 0.1


def test_default_play_stays_action_free_and_demo_mode_rejects_the_flag(tmp_path):
    from claw_sim.record import RecordConfig, dataset_features

    assert set(dataset_features(RecordConfig(mode="play"))) == {CAMERA}
    assert {"action", "observation.state"} <= set(dataset_features(RecordConfig(mode="play", record_actions=True)))
    out = run_cli(["claw-sim-record", "--mode=demo", "--record_actions=true", f"--root={tmp_path / 'x'}"], check=False)
    assert out.returncode != 0 and "--record_actions=true is a play-mode flag" in out.stderr


def test_claw_forward_ignores_the_action_column(play_with_actions):
    """The same clips give the same loss with and without `action` (and `observation.state`) in the batch."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.feature_utils import dataset_to_policy_features

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy
    from lerobot_policy_claw.claw.processor_claw import make_claw_pre_post_processors

    repo_id, root = play_with_actions
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    features = dataset_to_policy_features(meta.features)
    cfg = ClawConfig(**TINY_CLAW_KW, image_size=16, device="cpu",
                     input_features={k: f for k, f in features.items() if k != "action"},
                     output_features={"action": features["action"]})  # fmt: skip
    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav", delta_timestamps=resolve_delta_timestamps(cfg, meta))
    torch.manual_seed(0)
    policy = ClawPolicy(cfg)
    pre, _ = make_claw_pre_post_processors(cfg, dataset_stats=meta.stats)
    items = [ds[i] for i in (0, 3)]
    full = {k: torch.stack([it[k] for it in items]) for k in items[0] if isinstance(items[0][k], torch.Tensor)}
    assert "action" in full
    images_only = {k: v for k, v in full.items() if k.startswith(CAMERA)}
    losses = []
    for batch in (full, images_only):
        torch.manual_seed(1)
        loss, _ = policy.forward(pre(dict(batch)))
        losses.append(float(loss.detach()))
    assert losses[0] == losses[1]


@pytest.mark.slow
def test_claw_trains_on_play_with_actions(play_with_actions, tmp_path):
    repo_id, root = play_with_actions
    out = tmp_path / "train"
    run_cli(["lerobot-train", "--policy.type=claw", *TINY_CLAW_FLAGS, "--policy.image_size=16",
             "--policy.diagnostics_freq=0", "--policy.adversarial_steps=2", f"--dataset.repo_id={repo_id}",
             f"--dataset.root={root}", "--dataset.video_backend=pyav", "--policy.device=cpu", "--wandb.enable=false",
             "--num_workers=0", "--batch_size=2", "--steps=2", "--save_freq=2", "--log_freq=1", f"--output_dir={out}"],
            env={"OMP_NUM_THREADS": "1"}, timeout=600)  # fmt: skip
    model_dir = out / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((model_dir / "config.json").read_text())
    assert config["type"] == "claw" and config["image_key"] == CAMERA
    assert (model_dir / "model.safetensors").is_file()
