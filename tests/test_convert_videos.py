"""claw-convert-videos end to end: a nested folder of mp4/webm/mov/avi play videos at mixed rates and sizes."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from ssv2_fixtures import clip_frames, open_in_dataset_viz, read_episodes, train_claw_two_steps, write_video

# relative path -> (codec, fps, number of frames, height, width)
VIDEOS = {
    "human/c.avi": ("mpeg4", 12, 10, 48, 64),
    "robot/a.mp4": ("libx264", 24, 16, 48, 64),
    "robot/d.mov": ("libx264", 12, 9, 96, 128),
    "robot/sub/b.webm": ("libvpx-vp9", 12, 11, 48, 64),
}
# At the common 12 fps of the first readable video (human/c.avi): a.mp4 keeps every other frame.
EXPECTED_FRAMES = {"human/c.avi": 10, "robot/a.mp4": 8, "robot/d.mov": 9, "robot/sub/b.webm": 11}
EXPECTED_TASKS = {
    "human/c.avi": "wave at the camera",
    "robot/a.mp4": "stack the red cup",
    "robot/d.mov": "play",
    "robot/sub/b.webm": "play",
}
EXPECTED_EMBODIMENT = {
    "human/c.avi": "human",
    "robot/a.mp4": "robot",
    "robot/d.mov": "robot",
    "robot/sub/b.webm": "robot",
}


@pytest.fixture(scope="module")
def play_folder(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("play_videos")
    videos = root / "videos"
    for i, (rel, (codec, fps, n, h, w)) in enumerate(sorted(VIDEOS.items())):
        write_video(videos / rel, clip_frames(100 + i, n, h, w), fps=fps, codec=codec)
    (videos / "robot" / "a.txt").write_text("stack the  red cup\n")  # sidecar task text
    (videos / "human" / "broken.mov").write_bytes(
        os.urandom(3000)
    )  # sorts first: the size probe must skip it
    (videos / "human" / "notes.md").write_text("not a video")
    # Bad inputs, each a reported skip (docs/reference/claw-convert-videos.md "Bad input (tested)"):
    (videos / "human" / "empty.mp4").write_bytes(b"")  # empty_file
    whole = write_video(root / "tmp" / "t.webm", clip_frames(7, 30)).read_bytes()
    (videos / "robot" / "t.webm").write_bytes(whole[: len(whole) // 2])  # truncated
    write_video(videos / "robot" / "e.mp4", clip_frames(8, 8), codec="libx264")
    (videos / "robot" / "e.txt").write_bytes(b"caf\xe9 in latin-1")  # bad_sidecar: not UTF-8
    metadata = root / "meta.csv"
    metadata.write_text(
        "path,task,embodiment\nhuman/c.avi,wave at the camera,human\nhuman/gone.mp4,lost,human\n"
        "../outside.mp4,escape,human\n/abs/clip.mp4,absolute,human\n"  # unsafe_id: leave --videos_dir
        "human/notes.md,a note,human\n"  # bad_entry: a file, but not one of --extensions
    )
    return videos, metadata


def convert(videos, metadata, root, *extra, env=None, check=True):
    args = [f"--videos_dir={videos}", f"--metadata_file={metadata}", "--repo_id=local/play", f"--root={root}"]
    return run_cli(
        ["claw-convert-videos", *args, "--clips_per_part=2", *extra], env=env, check=check, timeout=900
    )


@pytest.fixture(scope="module")
def clean_play(play_folder, tmp_path_factory):
    root = tmp_path_factory.mktemp("play_clean") / "ds"
    convert(*play_folder, root)
    return root, read_episodes(root, "local/play", key_column="source_video")


def test_every_video_becomes_one_episode_with_its_task_embodiment_rate_and_size(clean_play):
    root, episodes = clean_play
    assert [ep["key"] for ep in episodes] == sorted(VIDEOS)
    for ep in episodes:
        key = ep["key"]
        assert ep["task"] == EXPECTED_TASKS[key]
        assert {it["embodiment"] for it in ep["items"]} == {EXPECTED_EMBODIMENT[key]}
        assert len(ep["frames"]) == EXPECTED_FRAMES[key]
        assert ep["frames"].shape[1:] == (3, 48, 64)  # robot/d.mov is resized to the common size
    i = sorted(VIDEOS).index("robot/a.mp4")
    source = clip_frames(100 + i, 16)[::2].transpose(0, 3, 1, 2)  # 24 -> 12 fps keeps frames 0, 2, 4, ...
    assert np.abs(episodes[i]["frames"].astype(int) - source).mean() < 6
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["fps"] == 12 and set(info["features"]) >= {
        "embodiment",
        "source_video",
        "observation.images.front",
    }


def test_report_names_every_bad_file_and_metadata_entry(play_folder, clean_play):
    videos, metadata = play_folder
    root, _ = clean_play
    report = json.loads((root / "meta" / "claw_conversion_report.json").read_text())
    skips = {s["key"]: s["reason"] for s in report["skipped"]}
    assert skips == {
        "human/broken.mov": "undecodable",
        "human/gone.mp4": "missing_video",
        "human/empty.mp4": "empty_file",
        "robot/t.webm": "truncated",
        "robot/e.mp4": "bad_sidecar",
        "../outside.mp4": "unsafe_id",
        "/abs/clip.mp4": "unsafe_id",
        "human/notes.md": "bad_entry",
    }
    detail = {s["key"]: s["detail"] for s in report["skipped"]}
    assert detail["robot/e.mp4"].startswith(f"{videos / 'robot' / 'e.txt'}: unreadable (")
    truncated = detail["robot/t.webm"]
    assert truncated.startswith(f"{videos / 'robot' / 't.webm'}: decoded ")
    assert truncated.endswith("the file is probably truncated")
    assert detail["human/empty.mp4"] == f"{videos / 'human' / 'empty.mp4'}: file is empty (0 bytes)"
    assert detail["../outside.mp4"] == f"{metadata}: path '../outside.mp4' leaves --videos_dir"
    assert detail["human/notes.md"] == f"{metadata}: human/notes.md has an extension outside --extensions"
    assert all(s["path"] is None for s in report["skipped"] if s["reason"] == "unsafe_id")  # never joined
    assert report["geometry_from"] == "human/c.avi"
    # Counted before decoding: broken.mov, empty.mp4 and t.webm are listed (default robot), then skipped.
    assert report["extra"]["embodiments_listed"] == {"human": 1, "robot": 6}
    assert {e["key"]: e["task"] for e in report["episodes"]} == EXPECTED_TASKS
    assert report["extra"]["sidecar_tasks"] == 1


def test_kill_then_resume_matches_the_clean_run(play_folder, clean_play, tmp_path):
    root = tmp_path / "ds"
    proc = convert(*play_folder, root, env={"CLAW_CONVERT_DEBUG_KILL": "after_episodes=3"}, check=False)
    assert proc.returncode == -9 and not root.exists()
    convert(*play_folder, root)
    resumed = read_episodes(root, "local/play", key_column="source_video")
    _, clean = clean_play
    assert [e["key"] for e in resumed] == [e["key"] for e in clean]
    for a, b in zip(resumed, clean, strict=True):
        assert a["task"] == b["task"]
        np.testing.assert_array_equal(a["frames"], b["frames"])


def test_image_only_mode_puts_the_embodiment_in_the_task(play_folder, tmp_path):
    videos, metadata = play_folder
    root = tmp_path / "image_only"
    convert(videos, metadata, root, "--extra_columns=false", "--resize=32", "--fps=6", "--embodiment=human")
    info = json.loads((root / "meta" / "info.json").read_text())
    assert not {"embodiment", "source_video"} & set(info["features"])
    assert info["fps"] == 6 and info["features"]["observation.images.front"]["shape"] == [32, 32, 3]
    report = json.loads((root / "meta" / "claw_conversion_report.json").read_text())
    tasks = {e["key"]: e for e in report["episodes"]}
    assert [e["frames"] for e in report["episodes"]] == [5, 4, 5, 6]  # every video resampled to 6 fps
    episodes = read_episodes(root, "local/play", key_column="index")
    assert [e["task"] for e in episodes] == [
        "wave at the camera [human]",
        "stack the red cup [human]",
        "play [human]",
        "play [human]",
    ]
    assert list(tasks) == sorted(VIDEOS)


def test_bad_flags_are_clear_errors(play_folder, tmp_path):
    videos, _ = play_folder
    bad_meta = tmp_path / "meta.json"
    bad_meta.write_text(json.dumps(["robot/a.mp4"]))
    no_path_column = tmp_path / "no_path.csv"
    no_path_column.write_text("file,task\nrobot/a.mp4,stack\n")
    invalid_json = tmp_path / "invalid.json"
    invalid_json.write_text('{"robot/a.mp4": ')
    empty_folder = tmp_path / "empty_folder"
    (empty_folder / "sub").mkdir(parents=True)
    (empty_folder / "sub" / "notes.md").write_text("not a video")
    from claw_dataset_tools.convert.videos_cli import ConvertVideosConfig, convert_videos
    from claw_dataset_tools.convert.work import ConversionError

    cases = [
        (dict(metadata_file=bad_meta), "meta.json: unknown JSON shape"),
        (
            dict(metadata_file=no_path_column),
            "no_path.csv: unknown CSV shape: the header must have a 'path' column",
        ),
        (dict(metadata_file=invalid_json), r"invalid.json: not valid JSON \("),
        (dict(videos_dir=empty_folder), "no video with extension mp4/webm/mov/avi/mkv under --videos_dir="),
        (dict(embodiment="robot arm"), "must be a plain tag"),
        (dict(resize=32, height=16, width=16), "either --resize or --height/--width"),
        (dict(videos_dir=tmp_path / "nope"), "is not a folder"),
        (dict(resize=16), "too small for the AV1 encoder"),  # SVT-AV1 would die with SIGFPE
        (dict(height=30, width=41, vcodec="h264"), "needs even sides"),
    ]
    for overrides, message in cases:
        cfg = ConvertVideosConfig(
            **{"videos_dir": videos, "repo_id": "local/x", "root": tmp_path / "out", **overrides}
        )
        with pytest.raises(ConversionError, match=message):
            convert_videos(cfg)
    proc = run_cli(
        [
            "claw-convert-videos",
            f"--videos_dir={tmp_path / 'nope'}",
            "--repo_id=local/x",
            f"--root={tmp_path / 'o'}",
        ],
        check=False,
    )
    assert proc.returncode == 2 and "--videos_dir=" in proc.stderr and "is not a folder" in proc.stderr


def test_max_clip_mb_skips_a_video_too_large_to_hold_in_memory(tmp_path):
    from claw_dataset_tools.convert.videos_cli import ConvertVideosConfig, convert_videos

    videos = tmp_path / "videos"
    long = write_video(videos / "long.mp4", clip_frames(1, 120), codec="libx264")  # 120 x 48x64x3 = 1.05 MiB
    write_video(videos / "short.mp4", clip_frames(2, 8), codec="libx264")
    cfg = ConvertVideosConfig(
        videos_dir=videos, repo_id="local/x", root=tmp_path / "out", max_clip_mb=1, clips_per_part=2
    )
    report = convert_videos(cfg)
    assert [e["key"] for e in report["episodes"]] == ["short.mp4"]
    (skip,) = report["skipped"]
    assert skip["key"] == "long.mp4" and skip["reason"] == "too_large"
    assert skip["detail"] == (
        f"{long}: 120 frames at 48x64 need about 1 MiB in memory (limit 1 MiB); "
        "pass a smaller --resize or raise --max_clip_mb"
    )


@pytest.mark.slow
def test_output_trains_claw_and_opens_in_dataset_viz(clean_play, tmp_path):
    root, _ = clean_play
    train_claw_two_steps("local/play", root, tmp_path / "train")
    open_in_dataset_viz("local/play", root, tmp_path / "viz")
