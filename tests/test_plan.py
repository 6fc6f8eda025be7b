"""claw-plan: visual planning with MPC-CEM against real envs (claw_ur5, Procgen), resume, bad input,
and planning with a true world model on an analytic grid world."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from conftest import run_cli

from claw_pipeline.common.lookup import LookupTable
from claw_pipeline.common.stats import success_summary
from claw_pipeline.plan import mpc
from claw_sim.plan_envs import PlanEnv, make_plan_env

TINY_CEM = ["--num_samples=4", "--num_elites=2", "--horizon=2", "--execute=2", "--iterations=2",
            "--max_iterations=2", "--problem_length=4", "--num_steps=2"]


def _record_lookup(root, env_name: str, episodes: int = 2, steps: int = 8, with_action: bool = True):
    """A small image (not video) LeRobotDataset of random play in `env_name`, with the true action."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    env = make_plan_env(env_name)
    feat = {"dtype": "int64", "shape": (1,), "names": ["a"]} if env.discrete else \
        {"dtype": "float32", "shape": (env.action_dim,), "names": [f"a{i}" for i in range(env.action_dim)]}
    features = {"observation.images.front": {"dtype": "image", "shape": (64, 64, 3),
                                             "names": ["height", "width", "channels"]}}
    if with_action:
        features["action"] = feat
    ds = LeRobotDataset.create("local/lookup", fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for ep in range(episodes):
        frame = env.reset(500 + ep)
        for _ in range(steps):
            action = env.random_action(rng)
            row = {"observation.images.front": frame, "task": "play"}
            if with_action:
                row["action"] = action
            ds.add_frame(row)
            frame = env.step(action)
        ds.save_episode()
    ds.finalize()
    env.close()
    return root


@pytest.fixture(scope="session")
def ur5_lookup(tmp_path_factory):
    return _record_lookup(tmp_path_factory.mktemp("plan") / "ur5_lookup", "claw_ur5")


@pytest.fixture(scope="session")
def tiny_claw(tmp_path_factory, ur5_lookup):
    """A tiny CLAW trained for 4 steps on the UR5 lookup frames (16², c = 2), saved as a checkpoint."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tiny_policies import TINY_CLAW_KW

    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    torch.manual_seed(0)
    features = {"observation.images.front": PolicyFeature(FeatureType.VISUAL, (3, 64, 64))}
    policy = ClawPolicy(ClawConfig(**TINY_CLAW_KW, image_size=16, num_action_tokens=2, num_sampling_steps=2,
                                   diagnostics_freq=0, device="cpu", input_features=features))
    ds = LeRobotDataset("local/lookup", root=ur5_lookup)
    frames = torch.stack([ds[i]["observation.images.front"] for i in range(8)])  # episode 0
    clips = torch.stack([frames[i:i + 3] for i in range(6)])  # (6, 3, 3, 64, 64)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    for _ in range(4):
        loss, _ = policy.forward({"observation.images.front": clips})
        opt.zero_grad()
        loss.backward()
        opt.step()
    out = tmp_path_factory.mktemp("plan") / "tiny_claw"
    policy.save_pretrained(out)
    return out


def _flags(ckpt, out, lookup, env="claw_ur5", problems=2):
    return [f"--policy.path={ckpt}", f"--env={env}", f"--problems={problems}", f"--output_dir={out}",
            "--lookup_dataset.repo_id=local/lookup", f"--lookup_dataset.root={lookup}", *TINY_CEM]


def _in_process(monkeypatch, args):
    """The console script's main() in this process (same code path, no interpreter start-up)."""
    from claw_pipeline.plan import cli as plan

    monkeypatch.setattr(sys, "argv", ["claw-plan", *args])
    try:
        plan.main()
    except SystemExit as exc:
        return exc.code
    return 0


def _lines(out):
    return [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]


def test_claw_plan_ur5_end_to_end_and_resume(tmp_path, tiny_claw, ur5_lookup, monkeypatch):
    out = tmp_path / "plan"
    proc = run_cli(["claw-plan", *_flags(tiny_claw, out, ur5_lookup)], timeout=300)
    assert "problem 2/2" in proc.stdout and "success over 2 problems" in proc.stdout, proc.stdout
    rows = _lines(out)
    assert [r["problem"] for r in rows] == [0, 1] and rows[0]["seed"] != rows[1]["seed"]
    for r in rows:
        assert len(r["problem_actions"]) == 4 and r["start_mse"] > 0.001
        for arm in ("claw", "random"):
            res = r[arm]
            assert set(res) >= {"success", "start_mse", "final_mse", "best_mse", "env_steps", "mpc_iterations",
                                "actions", "mse_per_iteration"}
            assert 1 <= res["mpc_iterations"] <= 2 and res["env_steps"] == 2 * res["mpc_iterations"]
            assert all(len(a) == 4 and all(-1 <= x <= 1 for x in a) for a in res["actions"])
            assert res["best_mse"] <= min(res["start_mse"], res["final_mse"]) + 1e-12
        assert len(r["claw"]["planned_costs"]) == r["claw"]["mpc_iterations"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["problems"] == 2 and summary["claw"]["n"] == 2 and summary["random"]["n"] == 2
    assert set(summary["claw"]) >= {"success_rate", "sem", "successes", "closer_than_start"}
    run = json.loads((out / "run.json").read_text())
    assert run["num_samples"] == 4 and run["sampler"] == "euler" and run["num_steps"] == 2
    # the viz problem: candidates and imagined rollouts, and a Rerun recording of them
    viz = np.load(out / "viz_problem.npz")
    n = rows[0]["claw"]["mpc_iterations"]
    assert viz["cand_frames"].shape == (n, 2, 4, 2, 16, 16, 3) and viz["cand_frames"].dtype == np.uint8
    assert viz["chosen"].shape == (n, 2) and viz["real"].shape[:2] == (n, 2)
    np.testing.assert_allclose(viz["real_mse"], rows[0]["claw"]["mse_per_iteration"])
    for i in range(n):  # the chosen plan is the lowest imagined cost of its decision, as the run reported
        j, k = viz["chosen"][i]
        assert viz["cand_costs"][i, j, k] == pytest.approx(rows[0]["claw"]["planned_costs"][i], rel=1e-5)
    from claw_pipeline.common.rrd import read_rrd

    ents = read_rrd(out / "plan.rrd")
    assert {"/plan/goal", "/plan/chosen/h0", "/plan/candidates/cem0/rank0", "/plan/real"} <= set(ents)
    from claw_pipeline.common.rrd import images
    from claw_pipeline.viz.cli import VizConfig, write_views

    again_rrd = write_views(VizConfig(view="plan", plan_file=out / "viz_problem.npz", output=tmp_path / "v.rrd"))
    shown = images(read_rrd(again_rrd)["/plan/chosen/h1"])
    assert len(shown) == n and all(np.array_equal(shown[i], viz["cand_frames"][i, *viz["chosen"][i], 1])
                                   for i in range(n))

    # A rerun skips finished problems; more problems only adds the new ones.
    stamps = [r["finished_at"] for r in rows]
    assert _in_process(monkeypatch, _flags(tiny_claw, out, ur5_lookup)) == 0
    assert [r["finished_at"] for r in _lines(out)] == stamps
    assert _in_process(monkeypatch, _flags(tiny_claw, out, ur5_lookup, problems=3)) == 0
    again = _lines(out)
    assert [r["problem"] for r in again] == [0, 1, 2] and [r["finished_at"] for r in again[:2]] == stamps
    assert json.loads((out / "summary.json").read_text())["problems"] == 3
    # ... but other settings into the same folder are refused
    assert _in_process(monkeypatch, [*_flags(tiny_claw, out, ur5_lookup), "--num_samples=6"]) == 2
    assert len(_lines(out)) == 3


def test_bad_inputs_are_clear_errors(tmp_path, tiny_claw, ur5_lookup, monkeypatch, capsys):
    from lerobot.policies.act.configuration_act import ACTConfig

    act = tmp_path / "act"
    ACTConfig(pretrained_backbone_weights=None, push_to_hub=False).save_pretrained(act)
    cases = [
        (_flags(act, tmp_path / "a", ur5_lookup), f"--policy.path={act} is a 'act' checkpoint"),
        (_flags(tiny_claw, tmp_path / "b", ur5_lookup, env="pong"), "--env='pong' is not a planning env"),
    ]
    no_action = _record_lookup(tmp_path / "no_action", "claw_ur5", episodes=1, steps=3, with_action=False)
    cases.append((_flags(tiny_claw, tmp_path / "c", no_action), f"--lookup_dataset.root={no_action} has no 'action'"))
    cases.append((_flags(tiny_claw, tmp_path / "d", tmp_path / "missing"), "is not a LeRobotDataset"))
    cases.append((_flags(tiny_claw, tmp_path / "e", ur5_lookup, env="procgen_ninja"),
                  "its action is float32 (4,), but procgen_ninja takes one int64 action index"))
    for args, message in cases:
        assert _in_process(monkeypatch, args) == 2, message
        err = capsys.readouterr().err
        lines = [x for x in err.splitlines() if x.startswith("claw-plan: error: ")]
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in err, err


def test_procgen_plan_and_replayable_starts(tmp_path, tiny_claw, monkeypatch):
    for name in ("procgen_ninja", "claw_ur5"):  # the same seed and actions replay the same frames
        env = make_plan_env(name)
        rng = np.random.default_rng(1)
        first = [env.reset(3)] + [env.step(env.random_action(rng)) for _ in range(5)]
        rng = np.random.default_rng(1)
        second = [env.reset(3)] + [env.step(env.random_action(rng)) for _ in range(5)]
        env.close()
        assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True)), name
    lookup = _record_lookup(tmp_path / "ninja_lookup", "procgen_ninja")
    out = tmp_path / "ninja"
    assert _in_process(monkeypatch, [*_flags(tiny_claw, out, lookup, env="procgen_ninja"), "--viz_problem=-1",
                                     "--policy.sampler=dpmpp_2m"]) == 0
    rows = _lines(out)
    assert len(rows) == 2 and not (out / "viz_problem.npz").exists()
    assert all(len(a) == 1 and 0 <= a[0] < 15 for r in rows for a in r["claw"]["actions"])
    assert json.loads((out / "run.json").read_text())["sampler"] == "dpmpp_2m"


class GridEnv(PlanEnv):
    """An analytic world: a blob on a black 16² image at one of 8x8 cells; 0 noop, 1-4 left/right/up/down."""

    name, discrete, num_actions = "grid", True, 5
    MOVES = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)]

    def reset(self, seed):
        rng = np.random.default_rng(seed)
        self.pos, self.done = (int(rng.integers(8)), int(rng.integers(8))), False
        self.frame = self.render(self.pos)
        return self.frame

    def _step(self, action):
        dx, dy = self.MOVES[int(action[0])]
        self.pos = (min(7, max(0, self.pos[0] + dx)), min(7, max(0, self.pos[1] + dy)))
        self.frame = self.render(self.pos)

    @staticmethod
    def render(pos):  # a Gaussian blob (sigma 3 px), so pixel MSE falls with the distance to the goal
        yy, xx = np.mgrid[0:16, 0:16]
        blob = np.exp(-((xx - 2 * pos[0] - 0.5) ** 2 + (yy - 2 * pos[1] - 0.5) ** 2) / 18.0)
        return np.repeat((blob * 255).round().astype(np.uint8)[..., None], 3, axis=2)


def test_true_world_model_plans_the_right_actions():
    """With the true dynamics as the world model, MPC-CEM + the lookup reaches every goal."""
    d = 8
    codes = F.normalize(torch.randn(5, d, generator=torch.Generator().manual_seed(0)), dim=-1)
    table = LookupTable(latents=codes, windows=torch.arange(5.0).view(5, 1, 1), dtype="int64")

    def true_rollout(obs, z):  # decode each latent to its action, move the dot read off the image
        actions = table.actions_for(z.reshape(-1, d)).reshape(*z.shape[:2])
        out = []
        for b in range(obs.shape[0]):
            y, x = np.unravel_index(int(obs[b, 0].argmax()), (16, 16))
            pos, frames = (int(x) // 2, int(y) // 2), []
            for a in actions[b]:
                dx, dy = GridEnv.MOVES[int(a)]
                pos = (min(7, max(0, pos[0] + dx)), min(7, max(0, pos[1] + dy)))
                frames.append(torch.from_numpy(GridEnv.render(pos)).permute(2, 0, 1).float() / 255)
            out.append(torch.stack(frames))
        return torch.stack(out)

    env = GridEnv()
    wins = 0
    for k in range(4):
        problem = mpc.make_problem(env, 10, k, 15, 0.001)
        gen = torch.Generator().manual_seed(k)
        res = mpc.run_plan(env, problem, true_rollout, table, 16, 0.001, execute=5, max_iterations=20,
                                generator=gen, latent_dim=d, num_samples=64, num_elites=16, iterations=5)
        # replaying the executed actions from the start reaches the final real frame it reported
        env.reset(problem.seed)
        for a in res.actions:
            frame = env.step(np.array(a))
        assert mpc.frame_mse(frame, problem.goal) == pytest.approx(res.final_mse)
        wins += res.success
        if res.success:
            assert res.final_mse < 0.001 and res.mpc_iterations <= 20
    assert wins == 4
    rnd = mpc.run_random(env, mpc.make_problem(env, 10, 0, 15, 0.001), 5, 20, 0.001)
    assert rnd.env_steps == 5 * rnd.mpc_iterations


def test_success_summary_sem():
    s = success_summary([True, False, True, True])
    assert s["success_rate"] == 0.75 and s["successes"] == 3 and s["n"] == 4
    assert s["sem"] == pytest.approx(np.std([1, 0, 1, 1], ddof=1) / 2)
    assert success_summary([True])["sem"] is None


@pytest.mark.parametrize("objective", ["claw", "lapo", "adaworld"])
def test_cem_plans_in_each_objectives_latent_space(objective):
    """claw-plan's CEM samples where each world model was trained: CLAW's unit sphere (as before the
    baselines), LAPO's codebook (its quantiser applied to the samples), AdaWorld's N(0, I) prior."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from tiny_policies import TINY_CLAW_KW

    from claw_pipeline.common.latent_spaces import latent_space
    from claw_pipeline.plan.cli import make_rollout_fn
    from lerobot_claw.planner import mpc_cem
    from lerobot_policy_claw.claw.configuration_claw import ClawConfig
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    torch.manual_seed(0)
    features = {"observation.images.front": PolicyFeature(FeatureType.VISUAL, (3, 16, 16))}
    policy = ClawPolicy(ClawConfig(**TINY_CLAW_KW, objective=objective, image_size=16, num_action_tokens=2,
                                   num_sampling_steps=2, diagnostics_freq=0, device="cpu", input_features=features))
    if objective == "lapo":  # one training-mode pass moves some codebook entries (the EMA)
        policy.train()
        policy.forward({"observation.images.front": torch.rand(8, 3, 3, 16, 16)})
    policy.eval()
    space = latent_space(policy)
    seen = []

    def rollout(obs, z, inner=make_rollout_fn(policy, 2, policy.config.sampler, torch.Generator().manual_seed(0))):  # noqa: B008  (bound once, on purpose)
        seen.append(z.clone())
        return inner(obs, z)

    obs, goal = torch.rand(3, 16, 16), torch.rand(3, 16, 16)
    kw = dict(horizon=2, num_samples=6, num_elites=3, iterations=2, latent_dim=32)
    result = mpc_cem(rollout, obs, goal, generator=torch.Generator().manual_seed(1), **kw, **space.cem_kwargs(2))
    latents = torch.cat([z.reshape(-1, 32) for z in seen] + [result.plan])
    norms = latents.norm(dim=-1)
    if objective == "claw":
        assert space.name == "unit_sphere" and torch.allclose(norms, torch.ones_like(norms), atol=1e-5)
        # Unchanged: the same plan as mpc_cem's own sphere projection with the same draws.
        fresh = make_rollout_fn(policy, 2, policy.config.sampler, torch.Generator().manual_seed(0))
        again = mpc_cem(fresh, obs, goal, generator=torch.Generator().manual_seed(1), **kw)
        assert torch.equal(again.plan, result.plan)
    elif objective == "lapo":
        q = policy.model.lam.quantizer
        assert space.name == "vq_codebook"
        assert 0 < int((q.ema_count > 0).sum()) < q.ema_count.numel()  # some entries used, not all
        for g in range(q.groups):  # every sub-vector is exactly one of its group's *used* codebook entries
            part = latents[:, g * q.code_dim:(g + 1) * q.code_dim]
            used = q.codebook[g][q.ema_count[g] > 0]
            assert (part[:, None] - used[None]).abs().amax(-1).min(dim=1).values.max() == 0
        assert not torch.allclose(norms, torch.ones_like(norms), atol=1e-3)
    else:
        assert space.name == "gaussian_prior"
        first = seen[0].reshape(-1)  # the first CEM iteration draws from N(0, I), not projected
        assert abs(float(first.std()) - 1.0) < 0.2 and abs(float(first.mean())) < 0.2
        assert norms.std() > 0.1 and not torch.allclose(norms, torch.ones_like(norms), atol=1e-2)
    assert space.contains(latents)
