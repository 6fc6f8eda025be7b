"""`claw-paper-eval --table=3`: the quick preset end to end on one task (every row, every real
command), resume and refusal, the seed-disjointness checks, and the report's paired statistics on
generated eval files."""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import run_cli

from claw_pipeline.common.stats import paired_pooled_test
from claw_pipeline.paper_eval.table3.presets import PRIMARY_ROWS, ROWS, UNFROZEN_ROWS, get_table3_preset
from claw_pipeline.paper_eval.table3.report import build_table3
from claw_pipeline.paper_eval.table3.stages import Table3Pipeline

TASK = "push_duck"
CMD = ["claw-paper-eval", "--table=3", "--preset=quick", f"--envs={TASK}"]
PRESET = get_table3_preset("quick")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_eval_t3") / "t3"
    proc = run_cli([*CMD, f"--output_dir={out}"], timeout=1800)
    return out, proc


def _features(root: Path) -> dict:
    return json.loads((root / "meta" / "info.json").read_text())["features"]


@pytest.mark.slow
def test_quick_table3_has_every_row_test_and_the_curve(quick_run):
    out, _ = quick_run
    report = json.loads((out / "report.json").read_text())
    variants = [f"{r}_unfrozen" for r in UNFROZEN_ROWS]
    assert report["rows"] == [*ROWS, *variants]
    for row in report["rows"]:
        cell = report["table3"][row][TASK]
        seeds = PRESET.seeds if row in PRIMARY_ROWS else PRESET.baseline_seeds
        n = PRESET.eval_episodes if row in PRIMARY_ROWS else PRESET.baseline_eval_episodes
        assert sorted(cell["per_seed"]) == [str(s) for s in seeds] and cell["n"] == n * len(seeds)
    assert {f"{r} − scratch" for r in report["rows"] if r != "scratch"} <= set(report["tests"])
    assert {"claw − claw_no_adv", "claw − lapa", "claw − adaworld"} <= set(report["tests"])
    assert report["tests"]["claw − scratch"]["pairs"] == {TASK: PRESET.eval_episodes * len(PRESET.seeds)}
    assert [t["target"].split(" ")[0] for t in report["targets"]][:3] == ["Oracle", "CLAW", "CLAW"]
    curve = report["curve"][TASK]
    assert set(curve) == set(PRIMARY_ROWS) and all(set(v) == {"1", "2"} for v in curve.values())
    png = Path(report["curve_png"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "table3_curve.png" in (out / "report.md").read_text()
    # Every row is evaluated on the same seeds (paired), on the wide layouts.
    for log in (out / "logs").glob("eval_*.log"):
        marker = json.loads((out / ".stages" / f"{log.stem}.json").read_text())
        assert "--seed=5000" in marker["command"] and "--env.layout=wide" in marker["command"]


@pytest.mark.slow
def test_quick_table3_task_videos_hold_no_action_and_no_shared_seed(quick_run):
    out, _ = quick_run
    videos = _features(out / "datasets" / "videos")
    assert "action" not in videos and "observation.state" not in videos and "observation.images.front" in videos
    assert "action" in _features(out / "datasets" / f"videos_{TASK}")  # the Oracle's copy keeps them
    seeds = json.loads((out / "seeds.json").read_text())
    sets = {kind: {s for a, b in runs for s in range(a, b + 1)} for kind, runs in seeds.items()}
    assert set(sets) == {"play (ur5e)", "play (hand)", "task videos", "labelled demos", "evaluation"}
    kinds = list(sets)
    assert all(not (sets[a] & sets[b]) for i, a in enumerate(kinds) for b in kinds[i + 1:])
    # The relabelled videos are the action-free ones with the latent as their action.
    latent = _features(out / "datasets" / "latent_claw_s1000")
    assert latent["action"]["shape"][0] > 0 and "observation.state" not in latent


@pytest.mark.slow
def test_quick_table3_resumes_and_refuses_other_sizes(quick_run):
    out, _ = quick_run
    first = json.loads((out / "report.json").read_text())
    again = run_cli([*CMD, f"--output_dir={out}"], timeout=900)
    report = json.loads((out / "report.json").read_text())
    assert all(st["status"] == "skipped" for st in report["stages"])
    assert len(re.findall(r"\] .* \.\.\. skipped", again.stdout)) == len(report["stages"])
    assert report["table3"] == first["table3"] and report["tests"] == first["tests"]
    refused = run_cli([*CMD, "--finetune_steps=3", f"--output_dir={out}"], check=False, timeout=900)
    assert refused.returncode == 2 and "other settings" in refused.stderr


def test_bad_table3_flags_are_clear_errors(tmp_path):
    cases = [
        ([*CMD[:3], "--envs=crafter"], "give a non-empty subset of"),
        ([*CMD, "--bc_steps=3"], "--bc_steps: not a setting of --table=3"),
        (["claw-paper-eval", "--table=7", "--preset=quick", "--task_videos=5"], "--task_videos: not a setting of --table=7"),
        ([*CMD, "--demo_counts=5,5"], "distinct numbers of demos"),
        # 1,700 demos may use seeds up to 5,099: into the quick evaluation's 5,000 and 5,001.
        ([*CMD, "--demo_counts=1700"], "labelled demos and evaluation on 5000..5001"),
        ([*CMD, "--rows=claw,oracle"], "with scratch in it"),
        ([*CMD, "--rows=scratch,lapo"], "give a subset of"),
    ]
    for args, message in cases:
        proc = run_cli([*args, f"--output_dir={tmp_path / 'x'}"], check=False, timeout=900)
        assert proc.returncode == 2 and message in proc.stderr, (args, proc.stderr[-500:])
    assert not (tmp_path / "x").exists()


def _config(out: Path, **kw) -> SimpleNamespace:
    fields = dict(table=3, preset="quick", output_dir=out, envs=[TASK], task_videos=None, demo_counts=None,
                  pretrain_steps=None, finetune_steps=None, eval_episodes=None, claw_steps=None, batch_size=None,
                  seeds=None, baseline_seeds=None, device=None, jobs=None, train_episodes=None, rows=[],
                  crafter_train_episodes=None, num_samples=None, problems=None, lookup_episodes=None, bc_steps=None)
    return SimpleNamespace(**{**fields, **kw})


def _fake_recording(root: Path, seeds: list[int], features: dict) -> None:
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "claw_sim_record.json").write_text(json.dumps({"episodes": [{"seed": s} for s in seeds]}))
    (root / "meta" / "info.json").write_text(json.dumps({"features": features, "total_frames": 1}))


def test_the_seed_check_fails_when_recorded_seeds_overlap(tmp_path):
    """The check stage reads what the recorders kept: a demo recorded on a task video's seed (or
    videos that still hold an action) fail the run before anything is trained on them."""
    pipe = Table3Pipeline(_config(tmp_path / "run"))
    image = {"observation.images.front": {}}
    for i, (_, root) in enumerate(pipe.play.values()):
        _fake_recording(root, [100_000 * (i + 1)], image)
    _fake_recording(pipe.videos_with_actions[TASK][1], [300_000, 300_001], {**image, "action": {}})
    for (_, k), (_, root) in pipe.demos.items():
        _fake_recording(root, list(range(k)), {**image, "action": {}})
    _fake_recording(pipe.videos[1], [], image)
    pipe.root.mkdir(exist_ok=True)
    pipe._write_seeds()  # disjoint: passes and writes seeds.json
    assert json.loads(pipe.seeds_file.read_text())["task videos"] == [[300_000, 300_001]]
    demo_root = pipe.demos[(TASK, 2)][1]
    (demo_root / "meta" / "claw_sim_record.json").write_text(json.dumps({"episodes": [{"seed": 0}, {"seed": 300_001}]}))
    with pytest.raises(ValueError, match="share seeds.*labelled demos.*300001"):
        pipe._write_seeds()
    (demo_root / "meta" / "claw_sim_record.json").write_text(json.dumps({"episodes": [{"seed": 0}, {"seed": 1}]}))
    (pipe.videos[1] / "meta" / "info.json").write_text(json.dumps({"features": {**image, "action": {}}}))
    with pytest.raises(ValueError, match="still hold action"):
        pipe._write_seeds()


def _eval_info(path: Path, scores: list[float]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"per_task": [{"metrics": {"sum_rewards": scores}}]}))
    return path


def test_report_pairs_rows_on_shared_seeds_and_measures_the_gap(tmp_path):
    """Two tasks, scratch / claw / oracle on seeds 1 and 2, LAPA on seed 1 with fewer trials: every
    comparison uses only the trials both rows have, index by index, and pools the tasks equally."""
    scores = {
        ("scratch", "a", 4, 1): [0, 0, 1, 0], ("scratch", "a", 4, 2): [0, 1, 0, 0],
        ("scratch", "b", 4, 1): [0, 0, 0, 0], ("scratch", "b", 4, 2): [1, 0, 0, 0],
        ("claw", "a", 4, 1): [1, 0, 1, 0], ("claw", "a", 4, 2): [0, 1, 1, 0],
        ("claw", "b", 4, 1): [0, 1, 0, 0], ("claw", "b", 4, 2): [1, 0, 0, 0],
        ("oracle", "a", 4, 1): [1, 1, 1, 0], ("oracle", "a", 4, 2): [1, 1, 1, 1],
        ("oracle", "b", 4, 1): [1, 1, 0, 1], ("oracle", "b", 4, 2): [1, 1, 0, 0],
        ("lapa", "a", 4, 1): [1, 1], ("lapa", "b", 4, 1): [0, 0],
        ("scratch", "a", 2, 1): [0, 0, 0, 0], ("claw", "a", 2, 1): [0, 0, 1, 0], ("oracle", "a", 2, 1): [1, 0, 1, 0],
    }
    evals = {key: _eval_info(tmp_path / "{}_{}_k{}_s{}".format(*key) / "eval_info.json", v) for key, v in scores.items()}
    report = build_table3(preset="quick", tasks=["a", "b"], k=4, demo_counts=[2, 4], evals=evals, seeds={},
                          protocol={}, root=tmp_path, stages=[], paths={}, total_wall_s=0.0)
    assert report["rows"] == ["scratch", "lapa", "claw", "oracle"]
    assert report["table3"]["claw"]["a"]["mean"] == pytest.approx(4 / 8)
    assert report["table3"]["claw"]["a"]["per_seed"]["2"]["mean"] == pytest.approx(0.5)
    claw = report["tests"]["claw − scratch"]
    want = paired_pooled_test({"a": ([1, 0, 1, 0, 0, 1, 1, 0], [0, 0, 1, 0, 0, 1, 0, 0]),
                               "b": ([0, 1, 0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 1, 0, 0, 0])})
    assert claw["difference"] == pytest.approx(want["difference"]) and claw["p"] == pytest.approx(want["p"])
    assert claw["pairs"] == {"a": 8, "b": 8} and claw["seeds"] == [1, 2]
    lapa = report["tests"]["lapa − scratch"]  # seed 1 only, its two trials against scratch's first two
    assert lapa["pairs"] == {"a": 2, "b": 2} and lapa["per_task"] == {"a": pytest.approx(1.0), "b": 0.0}
    assert report["tests"]["claw − lapa"]["per_task"] == {"a": pytest.approx(-0.5), "b": pytest.approx(0.5)}
    oracle = report["tests"]["oracle − scratch"]["difference"]
    share = next(t for t in report["targets"] if "50 %" in t["target"])
    assert share["value"] == f"{100 * claw['difference'] / oracle:.0f} %" and share["met"] is False
    # The curve: task a only (b has no point below K = 4), on the seeds every K has (seed 1).
    assert set(report["curve"]) == {"a"} and report["curve"]["a"]["claw"]["4"]["n"] == 4
    assert Path(report["curve_png"]).is_file()
