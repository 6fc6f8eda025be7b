"""`claw-lookup-eval` (Table 1's evaluation): the latent → action lookup has the known answer, the
CLI plays, writes and resumes episodes, and the tasks score what the recorders record."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import run_cli
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tiny_policies import TINY_CLAW_KW

from claw_pipeline.common.lookup import LookupDatasetConfig, build_lookup
from claw_pipeline.lookup_eval.cli import lookup_actor
from claw_sim.benchmarks.lookup_tasks import make_task_env, play_episode
from lerobot_policy_claw.claw.configuration_claw import ClawConfig
from lerobot_policy_claw.claw.modeling_claw import ClawPolicy
from lerobot_policy_claw.claw_latent_bc.configuration_claw_latent_bc import ClawLatentBCConfig
from lerobot_policy_claw.claw_latent_bc.modeling_claw_latent_bc import ClawLatentBCPolicy
from lerobot_policy_claw.claw_latent_bc.processor_claw_latent_bc import (
    make_claw_latent_bc_pre_post_processors,
)

CAMERA = "observation.images.front"
FRAMES = {CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}


@pytest.fixture(scope="module")
def lookup_set(tmp_path_factory):
    root = tmp_path_factory.mktemp("lookup_eval") / "crafter_lookup"
    run_cli(["claw-record-env", "--env=crafter", "--mode=lookup", "--episodes=1", "--max_steps=12", "--seed=100000",
             "--repo_id=local/crafter_lookup", f"--root={root}"], timeout=600)
    return "local/crafter_lookup", root


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """An untrained tiny CLAW (its LAM labels the lookup set) and an untrained latent BC policy, saved."""
    out = tmp_path_factory.mktemp("lookup_ckpts")
    torch.manual_seed(0)
    ClawPolicy(ClawConfig(**TINY_CLAW_KW, image_size=16, device="cpu", input_features=FRAMES)).save_pretrained(out / "lam")
    cfg = ClawLatentBCConfig(input_features=FRAMES, output_features={"action": PolicyFeature(FeatureType.ACTION, (32,))},
                             pretrained_backbone_weights=None, unit_norm=True, device="cpu")
    ClawLatentBCPolicy(cfg).save_pretrained(out / "bc")
    pre, post = make_claw_latent_bc_pre_post_processors(cfg)
    pre.save_pretrained(out / "bc")
    post.save_pretrained(out / "bc")
    return out / "lam", out / "bc"


def test_a_lookup_latent_returns_its_own_true_action(lookup_set, checkpoints):
    repo_id, root = lookup_set
    lam = ClawPolicy.from_pretrained(str(checkpoints[0])).eval()
    env = make_task_env("greedy_wood")
    table = build_lookup(lam, LookupDatasetConfig(repo_id=repo_id, root=root), env)
    truth = np.asarray(LeRobotDataset(repo_id, root=root, video_backend="pyav").hf_dataset["action"]).reshape(-1)
    assert len(table.latents) == len(truth) - 1  # stride 1: pairs (o_i, o_i+1) of the 12-frame episode
    dist = torch.cdist(table.latents, table.latents) + 1e9 * torch.eye(len(table.latents))
    unique = [k for k in range(len(table.latents)) if float(dist[k].min()) > 1e-4]
    assert unique, "every latent has a twin: nothing to test"
    for k in unique:
        z = table.latents[k:k + 1].clone()
        act = lookup_actor(lambda frame, z=z: z, table)
        got = act(np.zeros((64, 64, 3), np.uint8), None)
        assert got.shape == (1, 1) and int(got[0, 0]) == int(truth[k]), (k, got, truth[k])
        # A latent a little off the entry still finds it (the nearest neighbour).
        near = lookup_actor(lambda frame, z=z: z + 1e-3 * float(dist[k].min()) * torch.randn_like(z), table)  # noqa: B023  (called within this iteration)
        assert int(near(None, None)[0, 0]) == int(truth[k])


def test_cli_plays_writes_and_resumes(lookup_set, checkpoints, tmp_path):
    (repo_id, root), (lam, bc) = lookup_set, checkpoints
    out = tmp_path / "eval"
    base = ["claw-lookup-eval", f"--policy.path={bc}", f"--lam.path={lam}", f"--lookup_dataset.repo_id={repo_id}",
            f"--lookup_dataset.root={root}", "--task=greedy_wood", "--max_steps=8", f"--output_dir={out}"]
    first = run_cli([*base, "--episodes=2"], timeout=600)
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert [r["episode"] for r in rows] == [0, 1] and [r["seed"] for r in rows] == [500000, 500001]
    assert all(r["steps"] == 8 and r["wood"] >= 0 and r["success"] == (r["wood"] > 0) for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["success"]["successes"] == sum(r["success"] for r in rows)
    assert summary["wood"]["scores"] == [float(r["wood"]) for r in rows]
    assert "episode 2/2" in first.stdout
    # A larger --episodes plays only the new one; finished episodes are kept as they were.
    again = run_cli([*base, "--episodes=3"], timeout=600)
    rows3 = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert rows3[:2] == rows and rows3[2]["episode"] == 2 and "2 of 3 episodes already" in again.stdout
    # Other settings into the same folder are refused; a wrong checkpoint type is named.
    refused = run_cli([*base[:-2], "--max_steps=9", f"--output_dir={out}", "--episodes=3"], check=False)
    assert refused.returncode == 2 and "other settings (max_steps" in refused.stderr
    wrong = run_cli([*base[:1], f"--policy.path={lam}", *base[2:], "--episodes=1"], check=False)
    assert wrong.returncode == 2 and "is a 'claw' checkpoint; claw-lookup-eval needs a claw_latent_bc one" in wrong.stderr


def test_cli_refuses_a_lam_other_than_the_one_that_labelled_the_policy(lookup_set, checkpoints, tmp_path):
    import shutil

    (repo_id, root), (lam, bc) = lookup_set, checkpoints
    policy, data = tmp_path / "bc", tmp_path / "latents"
    shutil.copytree(bc, policy)
    (policy / "train_config.json").write_text(json.dumps({"dataset": {"root": str(data)}}))
    (data / "meta").mkdir(parents=True)
    args = ["claw-lookup-eval", f"--policy.path={policy}", f"--lam.path={lam}", f"--lookup_dataset.repo_id={repo_id}",
            f"--lookup_dataset.root={root}", "--task=greedy_wood", "--max_steps=2", "--episodes=1"]
    (data / "meta" / "claw_relabel.json").write_text(json.dumps({"lam": {"sha256": "0" * 64, "path": "/elsewhere"}}))
    refused = run_cli([*args, f"--output_dir={tmp_path / 'a'}"], check=False)
    assert refused.returncode == 2 and "was trained on latents of another LAM (/elsewhere" in refused.stderr
    from claw_dataset_tools.relabel.lam import checkpoint_identity

    (data / "meta" / "claw_relabel.json").write_text(json.dumps({"lam": checkpoint_identity(str(lam))}))
    run_cli([*args, f"--output_dir={tmp_path / 'b'}"])


def test_single_wood_scores_what_the_recorder_records():
    """The scripted expert played through the task env gives the recorder's episode: same steps, one wood."""
    from claw_sim.benchmarks.crafter_expert import CrafterRecorder, WoodExpert

    seed = 3
    recorded = CrafterRecorder(task="single_wood").episode(seed, 500, lambda image, action: None)
    env = make_task_env("single_wood")
    experts = {}

    def act(frame, rng):
        expert = experts.setdefault(id(env.env), WoodExpert(env.env, seed, 0.05))
        return [np.array([expert.act()])]

    result = play_episode(env, seed, act)
    assert result["success"] and result["wood"] == 1 == recorded["wood"]
    assert result["steps"] == recorded["steps"] == recorded["first_wood_step"]


def test_ogbench_task_starts_from_the_recorders_scene_and_random_plays():
    from claw_sim.benchmarks.ogbench_oracle import OGBenchSceneRecorder

    first = []
    recorder = OGBenchSceneRecorder(task="open_drawer", render="flat")
    recorder.episode(7, 1, lambda image, action: first.append(np.array(image)))
    recorder.close()
    env = make_task_env("open_drawer", max_steps=3, render="flat")
    try:
        assert np.array_equal(env.reset(7), first[0])
        result = play_episode(env, 7, lambda frame, rng: env.random_action(rng)[None])
    finally:
        env.close()
    assert result["steps"] == 3 and result["success"] is False
