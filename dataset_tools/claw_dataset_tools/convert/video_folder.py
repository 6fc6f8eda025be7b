"""A folder of play recordings (mp4 / webm / mov / avi / mkv, recursive) -> the engine's work list.

Per-video task text and embodiment come, in this order of precedence, from a metadata file
(`--metadata_file`, CSV with columns `path,task,embodiment` or JSON `{path: {"task", "embodiment"}}`
or `{path: task}`), a sidecar `<video stem>.txt` next to the video (its text is the task), and the
defaults `--task` / `--embodiment`. Paths are relative to the videos folder, with `/`.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path, PurePosixPath

from .work import BAD_ENTRY, MISSING_VIDEO, UNSAFE_ID, ClipItem, ConversionError, sort_key

EMBODIMENT_COLUMN = "embodiment"
SOURCE_COLUMN = "source_video"
COLUMN_FEATURES = {
    EMBODIMENT_COLUMN: {"dtype": "string", "shape": (1,), "names": None},
    SOURCE_COLUMN: {"dtype": "string", "shape": (1,), "names": None},
}
DEFAULT_EXTENSIONS = ("mp4", "webm", "mov", "avi", "mkv")
BAD_SIDECAR = "bad_sidecar"
_TAG = re.compile(r"[A-Za-z0-9_\-]+")


def _check_embodiment(value: str, where: str) -> str:
    if not isinstance(value, str) or not _TAG.fullmatch(value):
        raise ConversionError(f"{where}: embodiment {value!r} must be a plain tag such as robot or human")
    return value


def load_metadata_file(path: Path) -> dict[str, dict]:
    """{relative path: {"task"?: str, "embodiment"?: str}} from a CSV or JSON file."""
    path = Path(path)
    if not path.is_file():
        raise ConversionError(f"--metadata_file={path} not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConversionError(f"{path}: not UTF-8 text ({exc})") from exc
    table: dict[str, dict] = {}
    if path.suffix.lower() == ".csv":
        reader = csv.DictReader(text.splitlines())
        if reader.fieldnames is None or "path" not in reader.fieldnames:
            raise ConversionError(
                f"{path}: unknown CSV shape: the header must have a 'path' column (and task, embodiment)"
            )
        for row in reader:
            table[row["path"]] = {k: v for k, v in row.items() if k in ("task", "embodiment") and v}
    elif path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConversionError(f"{path}: not valid JSON ({exc})") from exc
        if not isinstance(data, dict):
            raise ConversionError(
                f"{path}: unknown JSON shape: expected an object {{path: task or {{task, embodiment}}}}"
            )
        for key, value in data.items():
            if isinstance(value, str):
                table[key] = {"task": value}
            elif isinstance(value, dict):
                table[key] = {k: v for k, v in value.items() if k in ("task", "embodiment")}
            else:
                raise ConversionError(
                    f"{path}: entry {key!r}: expected a task string or an object, got {type(value).__name__}"
                )
    else:
        raise ConversionError(f"--metadata_file={path}: use a .csv or .json file")
    for key, entry in table.items():
        if "embodiment" in entry:
            _check_embodiment(entry["embodiment"], f"{path} entry {key!r}")
    return table


def _is_safe_relative(key: str) -> bool:
    p = PurePosixPath(key)
    return bool(key) and not p.is_absolute() and ".." not in p.parts and "\\" not in key and "\x00" not in key


def build_video_items(
    videos_dir: Path,
    task: str = "play",
    embodiment: str = "robot",
    metadata_file: Path | None = None,
    extensions: tuple[str, ...] = DEFAULT_EXTENSIONS,
    extra_columns: bool = True,
) -> tuple[list[ClipItem], dict]:
    """The sorted work list of every video under `videos_dir` and report extras."""
    videos_dir = Path(videos_dir)
    if not videos_dir.is_dir():
        raise ConversionError(f"--videos_dir={videos_dir} is not a folder")
    if not task.strip():
        raise ConversionError("--task must not be empty (LeRobot needs a task text per frame)")
    _check_embodiment(embodiment, "--embodiment")
    exts = {e.lower().lstrip(".") for e in extensions}
    videos = sorted(
        (p for p in videos_dir.rglob("*") if p.is_file() and p.suffix.lower().lstrip(".") in exts),
        key=lambda p: p.relative_to(videos_dir).as_posix(),
    )
    table = load_metadata_file(metadata_file) if metadata_file else {}
    items: list[ClipItem] = []
    sidecars = 0
    for video in videos:
        key = video.relative_to(videos_dir).as_posix()
        entry = dict(table.get(key, {}))
        sidecar = video.with_suffix(".txt")
        if "task" not in entry and sidecar.is_file():
            try:
                text = " ".join(sidecar.read_text(encoding="utf-8").split())
            except (UnicodeDecodeError, OSError) as exc:
                items.append(
                    ClipItem(
                        key,
                        str(video),
                        "",
                        skip_reason=BAD_SIDECAR,
                        skip_detail=f"{sidecar}: unreadable ({exc})",
                    )
                )
                continue
            if text:
                entry["task"] = text
                sidecars += 1
        clip_task = entry.get("task") or task
        clip_embodiment = entry.get("embodiment") or embodiment
        if extra_columns:
            columns = {EMBODIMENT_COLUMN: clip_embodiment, SOURCE_COLUMN: key}
        else:
            columns = {}
            clip_task = f"{clip_task} [{clip_embodiment}]"
        items.append(ClipItem(key, str(video), clip_task, columns))
    found = {it.key for it in items}
    for key in table:
        if key in found:
            continue
        if not _is_safe_relative(key):
            items.append(
                ClipItem(
                    key,
                    None,
                    "",
                    skip_reason=UNSAFE_ID,
                    skip_detail=f"{metadata_file}: path {key!r} leaves --videos_dir",
                )
            )
        elif (videos_dir / key).is_file():
            detail = f"{metadata_file}: {key} has an extension outside --extensions"
            items.append(ClipItem(key, None, "", skip_reason=BAD_ENTRY, skip_detail=detail))
        else:
            items.append(
                ClipItem(
                    key,
                    None,
                    "",
                    skip_reason=MISSING_VIDEO,
                    skip_detail=f"{metadata_file}: no video {videos_dir / key}",
                )
            )
    items.sort(key=lambda it: sort_key(it.key))
    embodiments: dict[str, int] = {}
    for it in items:
        if it.skip_reason is None:
            tag = it.columns.get(EMBODIMENT_COLUMN) or it.task.rsplit("[", 1)[-1].rstrip("]")
            embodiments[tag] = embodiments.get(tag, 0) + 1
    return items, {
        "sidecar_tasks": sidecars,
        "metadata_entries": len(table),
        "embodiments_listed": embodiments,
    }
