"""claw-demo's machinery without the heavy commands: resume, clean-up of half-written stages, report."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from claw_pipeline.common.stages import Stage, StageFailed, StageRunner
from claw_pipeline.common.stats import score_summary
from claw_pipeline.demo.cli import DemoConfig
from claw_pipeline.demo.pipeline import Pipeline
from claw_pipeline.demo.presets import TASKS, get_preset
from claw_pipeline.demo.report import build_report, read_progress_scores, render_markdown


def _writer(path: Path, text: str, fail: bool = False) -> list[str]:
    """A child process that writes `text` to `path` (and then fails, if asked) — a stand-in command."""
    code = f"import pathlib, sys; p = pathlib.Path({str(path)!r}); p.write_text({text!r}); sys.exit({int(fail)})"
    return [sys.executable, "-c", code]


def _stages(tmp: Path, fail_second: bool = False) -> list[Stage]:
    a, b = tmp / "out_a.txt", tmp / "out_b.txt"
    return [
        Stage("a", "stage a", a, _writer(a, "A")),
        Stage("b", "stage b", b, _writer(b, "half", fail=fail_second)),
    ]


def test_second_run_skips_every_finished_stage(tmp_path, capsys):
    first = StageRunner(tmp_path).run_all(_stages(tmp_path))
    assert [r.status for r in first] == ["ran", "ran"]
    (tmp_path / "out_a.txt").write_text("kept")  # a skipped stage must not be rerun (it would rewrite "A")
    second = StageRunner(tmp_path).run_all(_stages(tmp_path))
    assert [r.status for r in second] == ["skipped", "skipped"]
    assert (tmp_path / "out_a.txt").read_text() == "kept"
    assert [r.wall_s for r in second] == [r.wall_s for r in first]  # timings of the run that did the work
    out = capsys.readouterr().out
    assert "[1/2] stage a ... skipped" in out and "[2/2] stage b ... skipped" in out


def _writer_that_sees(path: Path, text: str, seen: Path) -> list[str]:
    """Like `_writer`, but first records in `seen` whether `path` was there when the command started."""
    code = (f"import pathlib; p = pathlib.Path({str(path)!r}); "
            f"pathlib.Path({str(seen)!r}).write_text('present' if p.exists() else 'absent'); p.write_text({text!r})")
    return [sys.executable, "-c", code]


def test_failed_stage_leaves_no_marker_and_its_output_is_redone(tmp_path):
    with pytest.raises(StageFailed, match="exited 1"):
        StageRunner(tmp_path).run_all(_stages(tmp_path, fail_second=True))
    out_b, seen = tmp_path / "out_b.txt", tmp_path / "seen.txt"
    assert out_b.read_text() == "half"  # the half-written output is still there...
    assert not (tmp_path / ".stages" / "b.json").exists()
    # ...and on resume it is removed before the stage runs again (the command does not find it),
    # then written anew; the finished stage a is not rerun.
    resumed = [_stages(tmp_path)[0], Stage("b", "stage b", out_b, _writer_that_sees(out_b, "B", seen))]
    results = StageRunner(tmp_path).run_all(resumed)
    assert [r.status for r in results] == ["skipped", "ran"]
    assert seen.read_text() == "absent" and out_b.read_text() == "B"
    assert (tmp_path / ".stages" / "b.json").exists() and (tmp_path / "logs" / "b.log").exists()


def test_marker_without_output_reruns_and_redo_forces_a_stage(tmp_path):
    StageRunner(tmp_path).run_all(_stages(tmp_path))
    (tmp_path / "out_a.txt").unlink()
    assert [r.status for r in StageRunner(tmp_path).run_all(_stages(tmp_path))] == ["ran", "skipped"]
    assert [r.status for r in StageRunner(tmp_path, redo={"b"}).run_all(_stages(tmp_path))] == ["skipped", "ran"]
    with pytest.raises(ValueError, match="unknown stages"):
        StageRunner(tmp_path, redo={"nope"}).run_all(_stages(tmp_path))


def test_check_failure_is_reported_with_the_reason(tmp_path):
    out = tmp_path / "x.txt"

    def check():
        raise FileNotFoundError("no checkpoint weights at somewhere")

    with pytest.raises(StageFailed, match="no checkpoint weights"):
        StageRunner(tmp_path).run_all([Stage("x", "stage x", out, _writer(out, "x"), check=check)])
    assert not (tmp_path / ".stages" / "x.json").exists()


def _eval_info(path: Path, scores: list[float]) -> Path:
    """An eval_info.json in lerobot 0.6.1's layout (per_task → metrics → sum_rewards = progress)."""
    path.mkdir(parents=True)
    info = {"per_task": [{"task_group": "claw_ur5", "task_id": 0,
                          "metrics": {"sum_rewards": scores, "max_rewards": [min(s, 1.0) for s in scores], "successes": [s > 0 for s in scores]}}],
            "overall": {"avg_max_reward": sum(scores) / len(scores)}}
    (path / "eval_info.json").write_text(json.dumps(info))
    return path / "eval_info.json"


def test_report_table_has_means_spread_and_trials(tmp_path):
    scores = {"scratch": [0.0, 1.0, 0.0, 1.0], "claw_act": [1.0, 1.0, 0.0, 1.0]}
    long_task = [0.0, 2.0, 3.0, 1.0]
    infos = {row: {t: _eval_info(tmp_path / f"{row}_{t}", long_task if t == "push_and_cover_duck" else s)
                   for t in TASKS} for row, s in scores.items()}
    diag = tmp_path / "diag.json"
    diag.write_text(json.dumps({"delta_psnr": 1.5, "leakage": {"zonly_psnr": 12.0, "baseline": 11.0}, "note": "x"}))
    stages = [{"name": "a", "title": "stage a", "status": "ran", "wall_s": 2.0}]
    report = build_report(preset="quick", tasks=list(TASKS), eval_infos=infos, diagnostics_path=diag,
                          stages=stages, paths={"rerun recording": "/x.rrd"}, total_wall_s=3.0)
    cell = report["table3"]["claw_act"]["push_duck"]
    assert cell["mean"] == pytest.approx(0.75) and cell["n"] == 4
    assert cell["std"] == pytest.approx(0.5) and cell["sem"] == pytest.approx(0.25)
    assert report["table3"]["scratch"]["push_and_cover_duck"]["mean"] == pytest.approx(1.5)
    assert report["diagnostics"] == {"delta_psnr": 1.5, "leakage.zonly_psnr": 12.0, "leakage.baseline": 11.0}
    md = render_markdown(report)
    assert "| Method | Push | Cover | Push-Cover |" in md
    assert "0.75 ± 0.50 (SEM 0.25, n=4)" in md and "1.50 ± 1.29" in md
    assert "/x.rrd" in md and "leakage.zonly_psnr" in md


def test_read_progress_scores_names_the_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="eval_info.json"):
        read_progress_scores(tmp_path / "nope" / "eval_info.json")
    assert score_summary([2.0])["std"] == 0.0 and math.isfinite(score_summary([2.0])["sem"])


def test_presets_and_pipeline_commands(tmp_path):
    with pytest.raises(ValueError, match="not a preset"):
        get_preset("huge")
    with pytest.raises(ValueError, match="--tasks"):
        Pipeline(DemoConfig(output_dir=tmp_path, tasks=["fly"]))
    pipe = Pipeline(DemoConfig(output_dir=tmp_path, quick=True, eval_episodes=3))
    stages = {s.name: s for s in pipe.stages()}
    # The paper's protocol: robot + hand play, 3 fine-tunes, 3 scratch runs, 6 evals, the recording.
    assert {"record_play_actions_ur5e", "record_play_actions_hand", "merge_play_actions", "strip_actions",
            "train_claw", "diagnose_claw", "relabel", "pretrain_claw_act", "viz"} <= set(stages)
    # --oracle=false records the play without actions and merges it directly.
    bare = {s.name for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True, oracle=False)).stages()}
    assert {"record_play_ur5e", "record_play_hand", "merge_play", "train_claw"} <= bare
    assert not any("actions" in n for n in bare)
    assert sum(n.startswith("eval_") for n in stages) == 9  # scratch, claw_act, oracle x 3 tasks
    ev = stages["eval_claw_act_cover_duck"].command
    assert "--eval.n_episodes=3" in ev and "--env.type=claw_ur5" in ev and "--env.task=cover_duck" in ev
    ft = stages["finetune_push_duck"].command
    assert "--policy.stage=finetune" in ft and any(a.startswith("--policy.path=") for a in ft)
    assert "--policy.pretrained_backbone_weights=null" in stages["scratch_push_duck"].command
    gpu = Pipeline(DemoConfig(output_dir=tmp_path, preset="gpu"))
    assert any("IMAGENET1K_V1" in a for a in next(s for s in gpu.stages() if s.name == "scratch_push_duck").command)
    # Every command is a console script of this venv.
    assert all(Path(s.command[0]).parent == Path(sys.executable).parent for s in stages.values())
    # The cpu preset decodes the CLAW stage's clips in a DataLoader worker; ACT stages load in-process;
    # --claw_num_workers overrides the preset.
    cpu = {s.name: s.command for s in Pipeline(DemoConfig(output_dir=tmp_path)).stages()}
    assert get_preset("cpu").claw_num_workers == 1
    assert "--num_workers=1" in cpu["train_claw"] and "--num_workers=0" in cpu["scratch_push_duck"]
    inproc = {s.name: s.command for s in Pipeline(DemoConfig(output_dir=tmp_path, claw_num_workers=0)).stages()}
    assert "--num_workers=0" in inproc["train_claw"]


def test_parallel_jobs_overlap_and_respect_dependencies(tmp_path):
    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    # `a` only finishes once `b` exists: with one job at a time it would time out.
    wait_for_b = [sys.executable, "-c",
                  f"import pathlib, time\nfor _ in range(600):\n    if pathlib.Path({str(b)!r}).exists(): break\n"
                  f"    time.sleep(0.05)\nelse: raise SystemExit('b never appeared')\npathlib.Path({str(a)!r}).write_text('A')"]
    copy_a = [sys.executable, "-c", f"import pathlib; pathlib.Path({str(c)!r}).write_text(pathlib.Path({str(a)!r}).read_text())"]
    stages = [Stage("a", "stage a", a, wait_for_b), Stage("b", "stage b", b, _writer(b, "B")),
              Stage("c", "stage c", c, copy_a, deps=("a",))]
    results = StageRunner(tmp_path, jobs=2).run_all(stages)
    assert [r.name for r in results] == ["a", "b", "c"] and c.read_text() == "A"
    with pytest.raises(ValueError, match="not earlier stages"):
        StageRunner(tmp_path).run_all([Stage("x", "x", c, copy_a, deps=("y",)), Stage("y", "y", a, copy_a)])


def test_parallel_failure_lets_running_stages_finish(tmp_path):
    ok, bad, later = tmp_path / "ok.txt", tmp_path / "bad.txt", tmp_path / "later.txt"
    stages = [Stage("bad", "stage bad", bad, _writer(bad, "x", fail=True)), Stage("ok", "stage ok", ok, _writer(ok, "ok")),
              Stage("later", "stage later", later, _writer(later, "l"), deps=("bad",))]
    with pytest.raises(StageFailed):
        StageRunner(tmp_path, jobs=2).run_all(stages)
    assert (tmp_path / ".stages" / "ok.json").exists() and not later.exists()


def test_report_shows_the_action_probe_beside_the_meters(tmp_path):
    infos = {row: {t: _eval_info(tmp_path / f"{row}_{t}", [0.0, 1.0]) for t in TASKS} for row in ("scratch", "claw_act")}
    diag = tmp_path / "diag.json"
    diag.write_text(json.dumps({"delta_psnr": 0.25, "latent_effective_rank": 3.5, "leakage_psnr": 0.01}))
    dims = ("dx", "dy", "dz", "gripper")
    probe = tmp_path / "probe.json"
    probe.write_text(json.dumps({
        "dataset": "local/probe",
        "action_probe": {"r2": dict(zip(dims, (0.5, 0.6, 0.7, None))), "mean_r2_xyz": 0.6,
                         "nn_error": dict.fromkeys(dims, 0.2), "nn_error_chance": dict.fromkeys(dims, 0.4),
                         "frame_stride": 1, "n_train_pairs": 30, "n_test_pairs": 10, "n_train_episodes": 3,
                         "n_test_episodes": 1},
        "pixel_anchor": {"r2": dict(zip(dims, (0.2, 0.3, 0.1, 0.0))), "mean_r2_xyz": 0.2, "pca_components": 32,
                         "image_size": 16},
        "leakage_probe": {"r2": {"x": 0.1}, "mean_r2": 0.1, "pixel_anchor_r2": {"x": 0.05}, "pixel_anchor_mean_r2": 0.05},
    }))  # fmt: skip
    kwargs = dict(preset="quick", tasks=list(TASKS), eval_infos=infos, diagnostics_path=diag, stages=[], paths={},
                  total_wall_s=1.0)  # fmt: skip
    report = build_report(**kwargs, probe_path=probe)
    assert report["action_probe"]["mean_r2_xyz"] == 0.6 and report["pixel_anchor"]["mean_r2_xyz"] == 0.2
    assert report["leakage_probe"]["mean_r2"] == 0.1 and report["probe_dataset"] == "local/probe"
    json.dumps(report)  # null R² of a constant dimension stays JSON
    md = render_markdown(report)
    section = md.split("### Action probe")[1].split("## Wall time")[0]
    assert "| action_probe R² (ridge, latent z) | +0.500 | +0.600 | +0.700 | – | +0.600 |" in section
    assert "| pixel_anchor R² (PCA-32 of o_(i+s) − o_i) | +0.200 | +0.300 | +0.100 | +0.000 | +0.200 |" in section
    assert "| NN lookup mean abs. error (z) | 0.200 | 0.200 | 0.200 | 0.200 |  |" in section
    table = [line for line in section.splitlines() if line.startswith("|")]
    assert {line.count("|") for line in table} == {7}, "a cell with a '|' in it would break the table"
    assert "leakage_probe" in section and "delta_psnr 0.25" in section and "latent_effective_rank 3.5" in section
    assert "fold" not in section  # a JSON without `cv` (older, or --probe_folds=0): no brackets
    # With claw-diagnose's cross-validation blocks they stand beside the headline figures.
    data = json.loads(probe.read_text())
    data["action_probe"]["cv"] = {"folds": 4, "values": [0.55, 0.58, 0.6, 0.6], "pooled": 0.5825, "std": 0.0236}
    data["leakage_probe"]["cv"] = {"folds": 4, "values": [0.1, 0.2, None, 0.1], "pooled": 0.1333, "std": None}
    probe.write_text(json.dumps(data))
    section = render_markdown(build_report(**kwargs, probe_path=probe)).split("### Action probe")[1]
    assert "| action_probe R² (ridge, latent z) | +0.500 | +0.600 | +0.700 | – | +0.600 (4-fold 0.58 ± 0.02) |" in section
    assert "| pixel_anchor R² (PCA-32 of o_(i+s) − o_i) | +0.200 | +0.300 | +0.100 | +0.000 | +0.200 |" in section
    assert "mean +0.100 (4-fold 0.13); pixel anchor on the same: +0.050." in section
    assert "4-fold cross-validation over the episodes" in section
    # Without a probe JSON the report has no probe keys and no section.
    bare = build_report(**kwargs)
    assert "action_probe" not in bare and "### Action probe" not in render_markdown(bare)


def test_probe_stages_record_held_out_play_with_actions(tmp_path):
    stages = {s.name: s for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True)).stages()}
    rec = stages["record_probe_play"].command
    assert "--record_actions=true" in rec and "--embodiment=ur5e" in rec
    assert f"--episodes={get_preset('quick').probe_play_episodes}" in rec
    probe_seed = int(next(a for a in rec if a.startswith("--seed=")).split("=")[1])
    play_seeds = [int(next(a for a in stages[f"record_play_actions_{e}"].command if a.startswith("--seed=")).split("=")[1])
                  for e in ("ur5e", "hand")]
    # Far from the training play (and the demos from 0, lerobot-eval from 1000) at every preset's size.
    max_play = max(p.play_episodes for p in (get_preset(n) for n in ("quick", "cpu", "gpu")))
    assert all(abs(probe_seed - s) > 10 * max_play for s in play_seeds) and probe_seed > 10_000
    diag = stages["diagnose_probe"]
    assert set(diag.deps) == {"train_claw", "record_probe_play"}
    assert any(str(stages["record_probe_play"].output) in a for a in diag.command)
    # The probe play is never merged into the training play.
    assert not any(str(stages["record_probe_play"].output) in a for a in stages["merge_play_actions"].command)
    bare = {s.name: s for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True, oracle=False)).stages()}
    assert not any(str(bare["record_probe_play"].output) in a for a in bare["merge_play"].command)
    assert "record_probe_play" not in {s.name for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True,
                                                                           probe_play_episodes=0)).stages()}
    with pytest.raises(ValueError, match="at least 2"):
        Pipeline(DemoConfig(output_dir=tmp_path, quick=True, probe_play_episodes=1))


def _flag(command: list[str], name: str) -> str | None:
    found = [a.split("=", 1)[1] for a in command if a.startswith(f"--{name}=")]
    return found[-1] if found else None


def test_layout_of_demos_evals_and_viz_but_not_play(tmp_path):
    assert {get_preset(n).layout for n in ("quick", "cpu", "gpu")} == {"table"}
    assert get_preset("cpu").eval_episodes >= 20  # issue 11: >= 20 trials per cell
    stages = {s.name: s for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True)).stages()}
    for name, st in stages.items():
        if name.startswith("record_demos_") or name == "viz":
            assert _flag(st.command, "layout") == "table", name
        elif name.startswith("eval_"):
            assert _flag(st.command, "env.layout") == "table", name
        elif name.startswith(("record_play", "record_probe_play")):
            # Play stays on the default (wide) layouts the CLAW results were measured on.
            assert _flag(st.command, "layout") is None, name
    wide = {s.name: s for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True, layout="wide")).stages()}
    assert _flag(wide["eval_oracle_push_duck"].command, "env.layout") == "wide"
    with pytest.raises(ValueError, match="--layout"):
        Pipeline(DemoConfig(output_dir=tmp_path, quick=True, layout="moon"))


def test_oracle_stages_pretrain_on_the_same_play_with_its_actions(tmp_path):
    pipe = Pipeline(DemoConfig(output_dir=tmp_path, quick=True))
    stages = {s.name: s for s in pipe.stages()}
    bare = {s.name: s for s in Pipeline(DemoConfig(output_dir=tmp_path, quick=True, oracle=False)).stages()}
    for emb in ("ur5e", "hand"):
        plain, with_actions = bare[f"record_play_{emb}"].command, stages[f"record_play_actions_{emb}"].command
        assert "--record_actions=true" in with_actions and "--record_actions=true" not in plain
        # Same embodiment, seeds, episodes and lengths as the action-free recording of --oracle=false:
        # the same frames (tests/test_sim_record_actions.py).
        for flag in ("embodiment", "seed", "episodes", "play_steps", "mode"):
            assert _flag(plain, flag) == _flag(with_actions, flag), (emb, flag)
        strip = stages[f"strip_state_{emb}"]
        assert "--operation.type=remove_feature" in strip.command
        assert "--operation.feature_names=[observation.state]" in strip.command
        assert _flag(strip.command, "root") == str(stages[f"record_play_actions_{emb}"].output)
        assert strip.deps == (f"record_play_actions_{emb}",)
    merge = stages["merge_play_actions"]
    assert "--operation.type=merge" in merge.command and set(merge.deps) == {"strip_state_ur5e", "strip_state_hand"}
    assert all(str(stages[f"strip_state_{e}"].output) in _flag(merge.command, "operation.roots") for e in ("ur5e", "hand"))
    # The CLAW trains on the same merged play with the action removed: the same frames by construction.
    strip = stages["strip_actions"]
    assert _flag(strip.command, "root") == str(merge.output) and strip.deps == ("merge_play_actions",)
    assert "--operation.feature_names=[action]" in strip.command
    assert _flag(stages["train_claw"].command, "dataset.root") == str(strip.output) == str(pipe.merged[1])
    assert stages["train_claw"].deps == ("strip_actions",)
    pre = stages["pretrain_oracle"].command
    latent_pre = stages["pretrain_claw_act"].command
    assert _flag(pre, "policy.pretrain_targets") == "actions" and _flag(pre, "policy.use_state") == "false"
    assert _flag(pre, "dataset.root") == str(merge.output) and _flag(pre, "steps") == _flag(latent_pre, "steps")
    # Same ACT architecture and flags as the latent pretraining, only the targets differ.
    assert [a for a in latent_pre if a.startswith("--policy.") and "pretrain_targets" not in a] == \
           [a for a in pre if a.startswith("--policy.") and a not in ("--policy.pretrain_targets=actions", "--policy.use_state=false")]
    for task in TASKS:
        ft, claw_ft = stages[f"finetune_oracle_{task}"].command, stages[f"finetune_{task}"].command
        assert _flag(ft, "policy.path") == str(pipe.oracle_pretrain_run / "checkpoints/last/pretrained_model")
        assert _flag(ft, "policy.stage") == "finetune" and _flag(ft, "policy.use_state") == "true"
        for flag in ("steps", "batch_size", "dataset.root", "seed"):
            assert _flag(ft, flag) == _flag(claw_ft, flag), flag
        ev = stages[f"eval_oracle_{task}"]
        assert ev.deps == (f"finetune_oracle_{task}",) and _flag(ev.command, "env.task") == task
        assert all(s.check is not None for s in (ev, stages[f"finetune_oracle_{task}"]))
    assert all(stages[n].check is not None for n in ("merge_play_actions", "pretrain_oracle", "strip_state_hand"))
    # The rows' state choice goes back into the oracle's fine-tune (its pretraining had none).
    no_state = replace(get_preset("quick"), act_args=(*get_preset("quick").act_args, "--policy.use_state=false"))
    pipe.p = no_state
    assert _flag({s.name: s for s in pipe.stages()}["finetune_oracle_push_duck"].command, "policy.use_state") == "false"
    # --oracle=false: no oracle stages, two rows.
    bare = Pipeline(DemoConfig(output_dir=tmp_path, quick=True, oracle=False))
    assert not any("oracle" in s.name or "play_actions" in s.name for s in bare.stages())
    assert set(bare.evals) == {"scratch", "claw_act"}
