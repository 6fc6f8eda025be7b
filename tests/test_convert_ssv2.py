"""claw-convert-ssv2 end to end on generated clips in the real SSv2 layout, bad inputs included."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import kill_when, run_cli
from ssv2_fixtures import (
    clip_frames,
    expected_class,
    expected_length,
    expected_task,
    make_ssv2,
    open_in_dataset_viz,
    read_episodes,
    train_claw_two_steps,
    write_video,
)

GOOD = [1, 2, 3, 4]
NON_ASCII_ID, NON_ASCII_LABEL = 9, "Putting café on a 桌子 — gently"
CONVERTED = ["1", "2", "3", "4", "9"]
EXPECTED_SKIPS = {
    "5": "empty_file",
    "6": "truncated",
    "7": "undecodable",
    "8": "missing_video",
    "10": "bad_entry",
    "30": "missing_label",
    "../evil": "unsafe_id",
    "a/b": "unsafe_id",
}


def make_bad_ssv2(root: Path) -> tuple[Path, Path]:
    """GOOD clips plus one of every bad input the converter must report."""
    videos, labels = make_ssv2(root, train_ids=GOOD + [NON_ASCII_ID], validation_ids=[20])
    train_path = labels / "something-something-v2-train.json"
    entries = json.loads(train_path.read_text())
    entries = [e if e["id"] != str(NON_ASCII_ID) else {**e, "label": NON_ASCII_LABEL} for e in entries]
    for clip_id in (5, 6, 7, 8, 10):
        template = "Putting [something] on a surface"
        entries.append(
            {"id": str(clip_id), "label": f"clip {clip_id}", "template": template, "placeholders": ["x"]}
        )
    entries[-1]["label"] = ""  # id 10: a label entry with no text
    entries += [
        {"id": "../evil", "label": "escape", "template": "x", "placeholders": []},
        {"id": "a/b", "label": "nested", "template": "x", "placeholders": []},
        "not an object",
        {"label": "an entry without an id"},
        dict(entries[1]),  # id 2 listed twice
    ]
    train_path.write_text(json.dumps(entries, ensure_ascii=False))
    (videos / "5.webm").write_bytes(b"")
    good = write_video(root / "tmp" / "6.webm", clip_frames(6, 30)).read_bytes()
    (videos / "6.webm").write_bytes(good[: len(good) // 2])
    (videos / "7.webm").write_bytes(os.urandom(4000))
    write_video(videos / "10.webm", clip_frames(10, 8))
    write_video(videos / "30.webm", clip_frames(30, 8))  # in no label file
    return videos, labels


def convert(videos, labels, root, *extra, env=None, check=True):
    args = [f"--videos_dir={videos}", f"--labels_dir={labels}", "--repo_id=local/ssv2", f"--root={root}"]
    return run_cli(
        ["claw-convert-ssv2", *args, "--clips_per_part=2", *extra], env=env, check=check, timeout=900
    )


@pytest.fixture(scope="module")
def ssv2_input(tmp_path_factory):
    return make_bad_ssv2(tmp_path_factory.mktemp("ssv2_input"))


@pytest.fixture(scope="module")
def clean_run(ssv2_input, tmp_path_factory):
    root = tmp_path_factory.mktemp("ssv2_clean") / "ds"
    proc = convert(*ssv2_input, root)
    return root, proc


@pytest.fixture(scope="module")
def clean_episodes(clean_run):
    return read_episodes(clean_run[0], "local/ssv2")


def test_clean_run_has_one_episode_per_good_clip_with_label_class_and_frames(
    ssv2_input, clean_run, clean_episodes
):
    root, proc = clean_run
    assert [ep["key"] for ep in clean_episodes] == CONVERTED
    for ep in clean_episodes:
        clip_id = int(ep["key"])
        assert ep["task"] == (NON_ASCII_LABEL if clip_id == NON_ASCII_ID else expected_task(clip_id))
        assert len(ep["frames"]) == expected_length(clip_id)
        assert {int(it["ssv2.class_index"]) for it in ep["items"]} == {expected_class(clip_id)}
        assert {it["ssv2.split"] for it in ep["items"]} == {"train"}
        assert [int(it["frame_index"]) for it in ep["items"]] == list(range(len(ep["frames"])))
        # Frames are the source clip's (two lossy codecs in a row: VP9 in, AV1 out).
        source = np.stack([f.transpose(2, 0, 1) for f in clip_frames(clip_id, expected_length(clip_id))])
        assert ep["frames"].shape == source.shape == (len(source), 3, 48, 64)
        assert np.abs(ep["frames"].astype(int) - source).mean() < 6
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["fps"] == 12 and "action" not in info["features"]
    assert not Path(f"{root}.parts").exists()  # work folder removed after the merge


def test_report_lists_every_skip_with_its_reason(clean_run):
    root, proc = clean_run
    report = json.loads((root / "meta" / "claw_conversion_report.json").read_text())
    assert report["status"] == "complete"
    assert report["counts"]["converted"] == len(CONVERTED)
    skips = {s["key"]: s["reason"] for s in report["skipped"]}
    for key, reason in EXPECTED_SKIPS.items():
        assert skips.get(key) == reason, (key, report["skipped"])
    assert report["skipped_by_reason"]["bad_entry"] == 3  # id 10, the string entry, the entry without id
    assert report["skipped_by_reason"]["duplicate_id"] == 1
    assert report["counts"]["skipped"] == len(report["skipped"]) == 11
    assert report["extra"]["other_split_videos"] == 1  # the validation clip is not a skip
    assert [e["key"] for e in report["episodes"]] == CONVERTED
    truncated = next(s for s in report["skipped"] if s["key"] == "6")
    assert "6.webm" in truncated["detail"] and "truncated" in truncated["detail"]
    assert "skipped 1 x truncated" in proc.stdout


def test_rerun_of_a_finished_conversion_is_a_no_op_and_other_settings_are_refused(ssv2_input, clean_run):
    root, _ = clean_run
    before = (root / "meta" / "claw_conversion_report.json").read_bytes()
    proc = convert(*ssv2_input, root)
    assert "already complete" in proc.stdout
    assert (root / "meta" / "claw_conversion_report.json").read_bytes() == before
    proc = convert(*ssv2_input, root, "--resize=32", check=False)
    assert proc.returncode == 2 and "other settings" in proc.stderr and "size" in proc.stderr


def test_kill_at_any_stage_then_resume_gives_the_clean_result(ssv2_input, clean_episodes, tmp_path):
    root = tmp_path / "ds"
    # 1) SIGKILL in the middle of part 1 (episode 3 saved, part not finalized).
    proc = convert(*ssv2_input, root, env={"CLAW_CONVERT_DEBUG_KILL": "after_episodes=3"}, check=False)
    assert proc.returncode == -9
    parts = tmp_path / "ds.parts" / "parts"
    assert (parts / "part-000001").exists() and not root.exists()
    journal = (tmp_path / "ds.parts" / "journal.jsonl").read_text().splitlines()
    assert [json.loads(line).get("part") for line in journal] == [None, 0]
    # 2) SIGKILL after a part is finalized on disk but before it is journaled.
    proc = convert(*ssv2_input, root, env={"CLAW_CONVERT_DEBUG_KILL": "before_journal=1"}, check=False)
    assert proc.returncode == -9 and "resuming: 1 of" in proc.stdout
    # 3) SIGKILL after the merge wrote the dataset, before the report marks it complete.
    proc = convert(*ssv2_input, root, env={"CLAW_CONVERT_DEBUG_KILL": "before_report"}, check=False)
    assert proc.returncode == -9 and root.exists()
    assert not (root / "meta" / "claw_conversion_report.json").exists()
    #    A shard in this state is not merged (docs: "refuses to start when a shard is unfinished").
    proc = run_cli(["claw-convert-ssv2", f"--merge_from={root}", "--repo_id=local/ssv2",
                    f"--root={tmp_path / 'merged'}"], check=False)  # fmt: skip
    assert proc.returncode == 2 and not (tmp_path / "merged").exists()
    assert (
        f"{root}: no finished conversion report ({root / 'meta' / 'claw_conversion_report.json'}); "
        "rerun that shard's command until it completes"
    ) in proc.stderr
    # 4) A plain rerun finishes.
    convert(*ssv2_input, root)
    resumed = read_episodes(root, "local/ssv2")
    assert [ep["key"] for ep in resumed] == [ep["key"] for ep in clean_episodes]
    for a, b in zip(resumed, clean_episodes, strict=True):
        assert a["task"] == b["task"]
        np.testing.assert_array_equal(a["frames"], b["frames"])  # same input, same encoder: bit-identical
    report = json.loads((root / "meta" / "claw_conversion_report.json").read_text())
    assert (
        report["counts"]["skipped"] == 11 and len({s["key"] + s["reason"] for s in report["skipped"]}) == 11
    )


def test_a_worker_killed_inside_the_pool_is_reported_and_the_rerun_resumes(ssv2_input, clean_episodes, tmp_path):
    root = tmp_path / "ds"
    env = {"CLAW_CONVERT_DEBUG_KILL": "after_episodes=2"}  # inherited by the spawned workers
    proc = convert(*ssv2_input, root, "--num_workers=2", env=env, check=False)
    assert proc.returncode == 3 and "worker process died" in proc.stderr and "Rerun the same command" in proc.stderr
    assert not root.exists()
    convert(*ssv2_input, root, "--num_workers=2")
    resumed = read_episodes(root, "local/ssv2")
    assert [ep["key"] for ep in resumed] == [ep["key"] for ep in clean_episodes]
    for a, b in zip(resumed, clean_episodes, strict=True):
        np.testing.assert_array_equal(a["frames"], b["frames"])


def test_workers_are_pinned_to_disjoint_cores_and_write_what_one_process_writes(ssv2_input, clean_episodes, tmp_path):
    root = tmp_path / "ds"
    convert(*ssv2_input, root, "--num_workers=2")
    timing = json.loads((root / "meta" / "claw_conversion_report.json").read_text())["timing"]
    assert 1 <= len(timing["worker_startup_seconds"]) <= 2 and all(s > 0 for s in timing["worker_startup_seconds"])
    cores = timing["worker_cores"]
    if len(os.sched_getaffinity(0)) >= 2 and len(cores) == 2:
        assert cores[0] and cores[1] and not set(cores[0]) & set(cores[1])
    converted = read_episodes(root, "local/ssv2")
    assert [ep["key"] for ep in converted] == [ep["key"] for ep in clean_episodes]
    for a, b in zip(converted, clean_episodes, strict=True):
        np.testing.assert_array_equal(a["frames"], b["frames"])


@pytest.fixture(scope="module")
def ssv2_shards(ssv2_input, tmp_path_factory) -> Path:
    """`<dir>/shard_0`, `<dir>/shard_1`: the two shards of the single-machine run."""
    shards = tmp_path_factory.mktemp("ssv2_shards")
    # (the pool path, --num_workers=2, is covered by the worker-kill test and its rerun)
    convert(*ssv2_input, shards / "shard_0", "--shard_index=0", "--num_shards=2")
    convert(*ssv2_input, shards / "shard_1", "--shard_index=1", "--num_shards=2")
    return shards


def test_shards_then_a_killed_and_rerun_merge_equal_the_single_machine_run(
    ssv2_shards, clean_episodes, tmp_path
):
    shard_reports = [
        json.loads((ssv2_shards / f"shard_{i}" / "meta" / "claw_conversion_report.json").read_text())
        for i in (0, 1)
    ]
    assert all(r["counts"]["converted"] > 0 for r in shard_reports)
    merged = tmp_path / "merged"
    merge_flags = [f"--merge_from={ssv2_shards}/shard_*", "--repo_id=local/ssv2", f"--root={merged}"]
    # A missing shard is refused before anything is written.
    proc = run_cli(
        ["claw-convert-ssv2", f"--merge_from={ssv2_shards}/shard_1", "--repo_id=local/ssv2",
         f"--root={merged}"],
        check=False,
    )
    assert proc.returncode == 2 and not merged.exists()
    assert "shards [1] given, expected 0..1 once each (missing [0])" in proc.stderr
    # A real SIGKILL in the middle of the merge (LeRobot's aggregate has created the dataset folder)...
    kill_when(["claw-convert-ssv2", *merge_flags], merged.exists, log=tmp_path / "killed_merge.log")
    assert merged.exists() and not (merged / "meta" / "claw_conversion_report.json").exists()
    assert '"merge_started"' in (tmp_path / "merged.parts" / "journal.jsonl").read_text()
    # ... then the same command deletes the torn dataset and merges again.
    run_cli(["claw-convert-ssv2", *merge_flags], timeout=900)
    assert not (tmp_path / "merged.parts").exists()
    episodes = read_episodes(merged, "local/ssv2")
    assert [ep["key"] for ep in episodes] == [ep["key"] for ep in clean_episodes]
    for a, b in zip(episodes, clean_episodes, strict=True):
        np.testing.assert_array_equal(a["frames"], b["frames"])
    report = json.loads((merged / "meta" / "claw_conversion_report.json").read_text())
    assert report["counts"]["converted"] == len(CONVERTED) and report["counts"]["skipped"] == 11
    assert [e["episode_index"] for e in report["episodes"]] == list(range(len(CONVERTED)))


def test_the_merge_refuses_a_duplicated_shard_and_a_shard_with_other_settings(
    ssv2_input, ssv2_shards, tmp_path
):
    from claw_dataset_tools.convert.ssv2_cli import ConvertSSv2Config, convert_ssv2
    from claw_dataset_tools.convert.work import ConversionError

    shard_0, shard_1 = ssv2_shards / "shard_0", ssv2_shards / "shard_1"
    merged = tmp_path / "merged"
    copy_of_0 = shutil.copytree(shard_0, tmp_path / "copy_of_shard_0")  # e.g. copied twice by mistake
    # Shard 1 of the same conversion, but at another size.
    other_size = tmp_path / "shard_1_at_32"
    convert(*ssv2_input, other_size, "--shard_index=1", "--num_shards=2", "--resize=32")
    cases = [
        (f"{shard_0},{copy_of_0},{shard_1}", "shards [0, 0, 1] given, expected 0..1 once each (missing [])"),
        (f"{shard_0},{other_size}", f"{other_size}: made with other settings (size: [48, 64] -> [32, 32])"),
    ]
    for merge_from, message in cases:
        cfg = ConvertSSv2Config(merge_from=merge_from, repo_id="local/ssv2", root=merged)
        with pytest.raises(ConversionError) as err:
            convert_ssv2(cfg)
        assert str(err.value) == message
        assert not merged.exists() and not (tmp_path / "merged.parts").exists()  # refused before writing


def test_an_unfinished_run_refuses_other_settings_and_changed_clips(tmp_path):
    from claw_dataset_tools.convert.ssv2_cli import ConvertSSv2Config, convert_ssv2
    from claw_dataset_tools.convert.work import ConversionError

    videos, labels = make_ssv2(tmp_path / "input", train_ids=[1, 2, 3, 4, 5])
    root, work = tmp_path / "ds", tmp_path / "ds.parts"
    proc = convert(videos, labels, root, env={"CLAW_CONVERT_DEBUG_KILL": "after_episodes=3"}, check=False)
    assert proc.returncode == -9 and not root.exists()

    def state() -> tuple:
        return (work / "journal.jsonl").read_bytes(), sorted(p.name for p in (work / "parts").iterdir())

    before = state()
    assert len(before[1]) == 2  # part 0 journaled, part 1 half-written
    # Other flags: refused with the difference, and the work folder is left as it was.
    proc = convert(videos, labels, root, "--resize=32", check=False)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert (
        f"{work} holds an unfinished conversion made with other settings (size: [48, 64] -> [32, 32]); "
        f"rerun with the same flags, or delete {work} to start over"
    ) in proc.stderr
    assert state() == before and not root.exists()
    # Input clips that changed: one label file entry dropped (its video stays: a missing_label skip,
    # so still 5 items), or one relabelled.
    train = labels / "something-something-v2-train.json"
    entries = json.loads(train.read_text())
    cfg = ConvertSSv2Config(
        videos_dir=videos, labels_dir=labels, repo_id="local/ssv2", root=root, clips_per_part=2
    )
    relabelled = [*entries[:-1], {**entries[-1], "label": "new"}]
    for changed in (entries[:-1], relabelled):
        train.write_text(json.dumps(changed))
        with pytest.raises(ConversionError) as err:
            convert_ssv2(cfg)
        assert str(err.value) == (
            f"the input clips changed since the conversion in {work} started (5 -> 5 clips); "
            f"restore them, or delete {work} to start over"
        )
        assert state() == before and not root.exists()


def test_a_clip_rewritten_in_place_before_the_resume_is_converted_again(tmp_path):
    """The work list is the same, but one converted clip got new bytes (another size) and one only a
    new mtime: their parts are redone (the log names each clip), the untouched part is kept, and the
    output holds the new frames, every clip once."""
    videos, labels = make_ssv2(tmp_path / "input", train_ids=[1, 2, 3, 4, 5, 6, 7])
    root, work = tmp_path / "ds", tmp_path / "ds.parts"
    # Parts of 2 clips: 0 = (1, 2), 1 = (3, 4), 2 = (5, 6) journaled; killed inside part 3 = (7).
    proc = convert(videos, labels, root, env={"CLAW_CONVERT_DEBUG_KILL": "after_episodes=7"}, check=False)
    assert proc.returncode == -9 and not root.exists()
    journaled = [json.loads(line) for line in (work / "journal.jsonl").read_text().splitlines()]
    assert [r.get("part") for r in journaled] == [None, 0, 1, 2]
    clip_1, clip_4 = videos / "1.webm", videos / "4.webm"
    assert journaled[1]["inputs"][str(clip_1)] == [clip_1.stat().st_size, clip_1.stat().st_mtime_ns]

    old_size = clip_1.stat().st_size
    new_frames = clip_frames(101, expected_length(1) + 2)  # other colours, two frames longer
    write_video(clip_1, new_frames)
    assert clip_1.stat().st_size != old_size
    stat_4 = clip_4.stat()
    os.utime(clip_4, ns=(stat_4.st_atime_ns, stat_4.st_mtime_ns + 10**9))  # same bytes, new mtime
    assert clip_4.stat().st_size == stat_4.st_size

    proc = convert(videos, labels, root)
    assert f"input clip {clip_1} changed since part 0 was written (size {old_size} -> " in proc.stdout
    assert (
        f"input clip {clip_4} changed since part 1 was written (mtime_ns {stat_4.st_mtime_ns} -> "
        f"{stat_4.st_mtime_ns + 10**9}); redoing part 1"
    ) in proc.stdout
    assert len([line for line in proc.stdout.splitlines() if line.startswith("input clip")]) == 2
    assert "resuming: 1 of 4 parts already done, 3 to go" in proc.stdout  # part 2 kept
    episodes = read_episodes(root, "local/ssv2")
    assert [ep["key"] for ep in episodes] == ["1", "2", "3", "4", "5", "6", "7"]
    for ep in episodes:
        clip_id = int(ep["key"])
        source = new_frames if clip_id == 1 else clip_frames(clip_id, expected_length(clip_id))
        source = np.stack([f.transpose(2, 0, 1) for f in source])
        assert ep["frames"].shape == source.shape, clip_id
        assert np.abs(ep["frames"].astype(int) - source).mean() < 6, clip_id
    report = json.loads((root / "meta" / "claw_conversion_report.json").read_text())
    assert [e["key"] for e in report["episodes"]] == [ep["key"] for ep in episodes]
    assert report["episodes"][0]["frames"] == len(new_frames)


def test_unknown_json_shape_is_a_clear_error_naming_the_file(tmp_path):
    from claw_dataset_tools.convert.ssv2_cli import ConvertSSv2Config, convert_ssv2
    from claw_dataset_tools.convert.work import ConversionError

    videos, labels = make_ssv2(tmp_path, train_ids=[1])
    train = labels / "something-something-v2-train.json"
    train.write_text(json.dumps({"videos": [{"id": "1"}]}))
    proc = convert(videos, labels, tmp_path / "out", check=False)
    assert proc.returncode == 2
    assert "something-something-v2-train.json: unknown JSON shape" in proc.stderr
    cfg = ConvertSSv2Config(videos_dir=videos, labels_dir=labels, repo_id="local/x", root=tmp_path / "out")
    train.write_text("[{")
    with pytest.raises(ConversionError, match="train.json: not valid JSON"):
        convert_ssv2(cfg)
    train.write_text("[]")
    (labels / "labels.json").write_text("[1, 2]")
    with pytest.raises(ConversionError, match="labels.json: unknown JSON shape"):
        convert_ssv2(cfg)
    (labels / "labels.json").unlink()
    with pytest.raises(ConversionError, match="labels.json not found"):
        convert_ssv2(cfg)
    assert not (tmp_path / "out").exists()


def test_nothing_usable_exits_nonzero_and_writes_no_dataset(tmp_path):
    videos, labels = make_ssv2(tmp_path, train_ids=[1, 2])
    for clip in videos.iterdir():
        clip.write_bytes(b"")
    (videos / "1.webm").write_bytes(os.urandom(100))  # the size probe must survive unreadable files too
    proc = run_cli(["claw-convert-ssv2", f"--videos_dir={videos}", f"--labels_dir={labels}", "--repo_id=local/x",
                    f"--root={tmp_path / 'out'}", "--resize=32", "--fps=12"], check=False)  # fmt: skip
    assert proc.returncode == 1
    assert not (tmp_path / "out").exists()
    report = json.loads((tmp_path / "out.parts" / "claw_conversion_report.json").read_text())
    assert report["status"] == "empty" and report["skipped_by_reason"] == {"empty_file": 1, "undecodable": 1}


def area_resize(frame: np.ndarray, size: int) -> np.ndarray:
    import cv2

    return cv2.resize(frame, (size, size), interpolation=cv2.INTER_AREA)


def mean_abs_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64)).mean())


def test_test_split_resize_crop_and_bracketed_class_keys(tmp_path):
    videos, labels = make_ssv2(tmp_path, train_ids=[1], test_ids=[3, 4], bracketed_class_keys=True, width=96)
    root = tmp_path / "test_split"
    run_cli(["claw-convert-ssv2", f"--videos_dir={videos}", f"--labels_dir={labels}", "--repo_id=local/t",
             f"--root={root}", "--split=test", "--resize=32", "--crop=center", "--camera_key=observation.images.cam"])  # fmt: skip
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.cam"]["shape"] == [32, 32, 3]
    episodes = read_episodes(root, "local/t", camera_key="observation.images.cam")
    # --crop=center cuts the 96x48 clip to its central 48x48 square before resizing; --crop=none
    # squashes the whole frame. The bar starts at x=0, outside the square: the two differ by far
    # more than the two lossy encodes (VP9 source, dataset video) change a frame.
    squashed_root = tmp_path / "test_split_squashed"
    run_cli(["claw-convert-ssv2", f"--videos_dir={videos}", f"--labels_dir={labels}", "--repo_id=local/t",
             f"--root={squashed_root}", "--split=test", "--resize=32", "--crop=none", "--camera_key=observation.images.cam"])  # fmt: skip
    squashed = read_episodes(squashed_root, "local/t", camera_key="observation.images.cam")
    for clip_id, cropped_ep, squashed_ep in zip((3, 4), episodes, squashed, strict=True):
        source = clip_frames(clip_id, expected_length(clip_id), height=48, width=96)
        want_crop = np.stack([area_resize(f[:, 24:72], 32) for f in source])
        want_squash = np.stack([area_resize(f, 32) for f in source])
        for got, own, other in ((cropped_ep, want_crop, want_squash), (squashed_ep, want_squash, want_crop)):
            frames = got["frames"].transpose(0, 2, 3, 1)  # (T, H, W, 3)
            assert got["key"] == str(clip_id) and frames.shape == own.shape
            err_own, err_other = mean_abs_error(frames, own), mean_abs_error(frames, other)
            assert err_own < 5 and err_other > 4 * err_own, (clip_id, err_own, err_other)
    assert [e["task"] for e in episodes] == ["unlabeled", "unlabeled"]
    assert {int(it["ssv2.class_index"]) for e in episodes for it in e["items"]} == {-1}
    # Bracketed labels.json keys resolve too (the real download drops the brackets, both work).
    from claw_dataset_tools.convert.ssv2_labels import build_ssv2_items

    items, extra = build_ssv2_items(videos, labels, "train")
    assert [it.columns["ssv2.class_index"] for it in items if it.skip_reason is None] == [expected_class(1)]
    assert extra["unknown_templates"] == {}


@pytest.mark.slow
def test_output_trains_claw_and_opens_in_dataset_viz(clean_run, tmp_path):
    root, _ = clean_run
    train_claw_two_steps("local/ssv2", root, tmp_path / "train")
    open_in_dataset_viz("local/ssv2", root, tmp_path / "viz")
