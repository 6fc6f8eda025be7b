"""Something-Something V2 as distributed -> the engine's work list.

Input layout: a folder of `<id>.webm` clips and a labels folder with
`something-something-v2-{train,validation,test}.json` (lists of
`{"id", "label", "template", "placeholders"}`; test entries carry only `id`) and `labels.json`
(template -> class index as a string; in the real download the key is the template with its
`[something]` brackets removed, so both spellings are matched after dropping the brackets).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from .work import (
    BAD_ENTRY,
    DUPLICATE_ID,
    MISSING_LABEL,
    MISSING_VIDEO,
    UNSAFE_ID,
    ClipItem,
    ConversionError,
    sort_key,
)

SPLITS = ("train", "validation", "test")
CLASSES_FILE = "labels.json"
CLASS_COLUMN = "ssv2.class_index"
ID_COLUMN = "ssv2.video_id"
SPLIT_COLUMN = "ssv2.split"
COLUMN_FEATURES = {
    CLASS_COLUMN: {"dtype": "int64", "shape": (1,), "names": None},
    ID_COLUMN: {"dtype": "string", "shape": (1,), "names": None},
    SPLIT_COLUMN: {"dtype": "string", "shape": (1,), "names": None},
}
_PLAIN_ID = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_\-.]*")


def split_file(labels_dir: Path, split: str) -> Path:
    return Path(labels_dir) / f"something-something-v2-{split}.json"


def is_plain_id(clip_id: str) -> bool:
    """A file-name stem only: no separators, no `..`, nothing hidden, ASCII word characters."""
    return bool(_PLAIN_ID.fullmatch(clip_id)) and ".." not in clip_id


def normalize_template(template: str) -> str:
    return " ".join(template.replace("[", "").replace("]", "").split())


def _load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ConversionError(f"{path}: not UTF-8 text ({exc}); the SSv2 label files are UTF-8 JSON") from exc
    except json.JSONDecodeError as exc:
        raise ConversionError(
            f"{path}: not valid JSON ({exc}); re-extract it from the SSv2 labels archive"
        ) from exc


def load_classes(labels_dir: Path) -> dict[str, int]:
    """labels.json -> {normalized template: class index}."""
    path = Path(labels_dir) / CLASSES_FILE
    data = _load_json(path)
    if not isinstance(data, dict):
        raise ConversionError(
            f"{path}: unknown JSON shape: expected an object template -> class index, got {type(data).__name__}"
        )
    classes = {}
    for template, index in data.items():
        try:
            classes[normalize_template(str(template))] = int(index)
        except (TypeError, ValueError) as exc:
            raise ConversionError(f"{path}: class index {index!r} of {template!r} is not an integer") from exc
    return classes


def load_split_entries(path: Path) -> list:
    data = _load_json(path)
    if not isinstance(data, list):
        shape = f"an object with keys {sorted(data)[:5]}" if isinstance(data, dict) else type(data).__name__
        raise ConversionError(
            f"{path}: unknown JSON shape: expected a list of {{id, label, template, placeholders}} entries, got {shape}"
        )
    return data


def build_ssv2_items(
    videos_dir: Path, labels_dir: Path, split: str, unlabeled_task: str = "unlabeled", video_ext: str = "webm"
) -> tuple[list[ClipItem], dict]:
    """The sorted work list of one split, and report extras (class table, warnings).

    Bad entries become skip items so every shard reports each of them exactly once; videos that are
    in no split file become `missing_label` skips; videos of the other splits are only counted.
    """
    videos_dir, labels_dir = Path(videos_dir), Path(labels_dir)
    if split not in SPLITS:
        raise ConversionError(f"--split={split!r} must be one of {', '.join(SPLITS)}")
    if not videos_dir.is_dir():
        raise ConversionError(
            f"--videos_dir={videos_dir} is not a folder (it should hold the <id>.{video_ext} clips)"
        )
    path = split_file(labels_dir, split)
    if not path.is_file():
        raise ConversionError(
            f"{path} not found: --labels_dir must hold the SSv2 label files of --split={split}"
        )
    entries = load_split_entries(path)
    classes = load_classes(labels_dir) if (labels_dir / CLASSES_FILE).is_file() else None
    if classes is None and split != "test":
        raise ConversionError(f"{labels_dir / CLASSES_FILE} not found: it maps templates to class indices")

    videos = {p.stem: p for p in videos_dir.iterdir() if p.suffix == f".{video_ext}" and p.is_file()}
    items: list[ClipItem] = []
    seen: set[str] = set()
    unknown_templates: dict[str, int] = {}
    for k, entry in enumerate(entries):
        where = f"{path.name} entry {k}"
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("id"), (str, int))
            or isinstance(entry.get("id"), bool)
        ):
            detail = (
                f"{where}: expected an object with an 'id', got {json.dumps(entry, ensure_ascii=False)[:80]}"
            )
            items.append(
                ClipItem(f"~{path.name}#{k:07d}", None, "", skip_reason=BAD_ENTRY, skip_detail=detail)
            )
            continue
        clip_id = str(entry["id"])
        if not is_plain_id(clip_id):
            detail = f"{where}: id {clip_id!r} is not a plain file name (separators, '..' or odd characters)"
            items.append(ClipItem(clip_id, None, "", skip_reason=UNSAFE_ID, skip_detail=detail))
            continue
        if clip_id in seen:
            items.append(
                ClipItem(
                    clip_id,
                    None,
                    "",
                    skip_reason=DUPLICATE_ID,
                    skip_detail=f"{where}: id {clip_id} listed twice",
                )
            )
            continue
        seen.add(clip_id)
        class_index = -1
        if split == "test" and "label" not in entry:
            task = unlabeled_task
        else:
            label = entry.get("label")
            if not isinstance(label, str) or not label.strip():
                detail = f"{where}: id {clip_id} has no text 'label'"
                items.append(ClipItem(clip_id, None, "", skip_reason=BAD_ENTRY, skip_detail=detail))
                continue
            task = " ".join(label.split())  # labels are free text; only whitespace is normalised
            template = entry.get("template")
            if isinstance(template, str) and classes is not None:
                found = classes.get(normalize_template(template))
                if found is None:
                    unknown_templates[template] = unknown_templates.get(template, 0) + 1
                else:
                    class_index = found
        video = videos.get(clip_id)
        if video is None:
            detail = f"{where}: no video {videos_dir / f'{clip_id}.{video_ext}'}"
            items.append(ClipItem(clip_id, None, task, skip_reason=MISSING_VIDEO, skip_detail=detail))
            continue
        columns = {CLASS_COLUMN: class_index, ID_COLUMN: clip_id, SPLIT_COLUMN: split}
        items.append(ClipItem(clip_id, str(video), task, columns))

    other_ids: set[str] = set()
    for other in SPLITS:
        other_path = split_file(labels_dir, other)
        if other != split and other_path.is_file():
            other_ids.update(
                str(e["id"]) for e in load_split_entries(other_path) if isinstance(e, dict) and "id" in e
            )
    other_split_videos = 0
    for stem, video in videos.items():
        if stem in seen:
            continue
        if stem in other_ids:
            other_split_videos += 1
            continue
        detail = f"{video}: in no label file of {labels_dir}"
        items.append(ClipItem(stem, str(video), "", skip_reason=MISSING_LABEL, skip_detail=detail))
    items.sort(key=lambda it: sort_key(it.key))
    extra = {
        "split": split,
        "other_split_videos": other_split_videos,
        "unknown_templates": unknown_templates,
        "classes": {str(v): k for k, v in sorted((classes or {}).items(), key=lambda kv: kv[1])},
    }
    return items, extra
