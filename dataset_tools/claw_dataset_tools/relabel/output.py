"""Where claw-relabel's latents go: the work dir's side files and manifest, then the derived dataset.

While it runs, finished windows' latents are side files (written atomically) next to a manifest
that a resume must match; at the end every row's latent is assembled, `action` is replaced and the
stats are redone.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from pathlib import Path

import numpy as np
import pandas as pd

from .windows import RelabelError, Window

MANIFEST = "manifest.json"
LATENT_KEY = "action"
ORIGINAL_ACTION_KEY = "original_action"
METADATA_FILE = "meta/claw_relabel.json"
EPISODE_END_RULE = "clamp_to_last_frame"


class LatentStore:
    """Latents of finished windows in `<work_dir>/latents/*.npz`, written atomically."""

    def __init__(self, work_dir: Path, rank: int):
        self.dir = work_dir / "latents"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.rank = rank

    def save(self, latents: dict[str, np.ndarray]) -> Path:
        name = f"rank{self.rank}-{time.time_ns()}-{uuid.uuid4().hex[:8]}"
        tmp = self.dir / f".{name}.tmp.npz"
        np.savez(tmp, **{k.replace(":", "_"): v for k, v in latents.items()})
        final = self.dir / f"{name}.npz"
        os.replace(tmp, final)  # a kill leaves at most a hidden .tmp file, never a half chunk
        return final

    def load(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for file in sorted(self.dir.glob("rank*.npz")):
            with np.load(file) as data:
                for k in data.files:
                    out.setdefault(k.replace("_", ":"), data[k])
        return out


def check_manifest(work_dir: Path, manifest: dict) -> None:
    """Resuming is only valid with the same checkpoint, dataset, camera, stride and window size."""
    file = work_dir / MANIFEST
    if file.is_file():
        old = json.loads(file.read_text())
        if old != manifest:
            diff = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
            raise RelabelError(
                f"--work_dir={work_dir} holds latents of a different run (differs in {diff}); delete it or pass "
                "another --work_dir to start over."
            )
        return
    work_dir.mkdir(parents=True, exist_ok=True)
    tmp = work_dir / f".{MANIFEST}.{uuid.uuid4().hex[:8]}"
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    os.replace(tmp, file)


def assemble(table: pd.DataFrame, windows: list[Window], stored: dict[str, np.ndarray]) -> np.ndarray:
    """Latents of every row of `table` (parquet order) from the windows' side-file entries."""
    missing = [w for w in windows if w.key not in stored]
    if missing:
        episodes = sorted({w.episode for w in missing})
        raise RelabelError(
            f"latents missing for {len(missing)} windows of episodes {episodes[:10]}{'...' if len(episodes) > 10 else ''}; "
            "a rank failed or was stopped: rerun the same command to complete them."
        )
    per_episode: dict[int, list[np.ndarray]] = {}
    for w in sorted(windows, key=lambda w: (w.episode, w.start)):
        per_episode.setdefault(w.episode, []).append(stored[w.key])
    episode_latents = {ep: np.concatenate(parts) for ep, parts in per_episode.items()}
    dim = next(iter(episode_latents.values())).shape[1]
    out = np.empty((len(table), dim), dtype=np.float32)
    for ep, rows in table.groupby("episode_index").indices.items():
        frame_index = table["frame_index"].to_numpy()[rows]
        out[rows] = episode_latents[int(ep)][frame_index]
    return out


def write_dataset(
    source, table: pd.DataFrame, latents: np.ndarray, output_repo_id: str, staging: Path
) -> None:
    """Derived dataset of `source` (a `LeRobotDataset`) at `staging`.

    `action` = latents, the old `action` → `original_action`, statistics recomputed.
    """
    from lerobot.datasets import dataset_tools

    latent_info = {
        "dtype": "float32",
        "shape": (latents.shape[1],),
        "names": [f"z{i}" for i in range(latents.shape[1])],
    }
    if LATENT_KEY in source.meta.features:
        # add_features refuses an existing name even when the same call removes it: two passes.
        info = dict(source.meta.features[LATENT_KEY])
        original = np.stack(table[LATENT_KEY].to_numpy()).astype(np.float32)
        first = staging.with_name(staging.name + ".pass1")
        if first.exists():
            shutil.rmtree(first)
        moved = dataset_tools.modify_features(
            source,
            add_features={ORIGINAL_ACTION_KEY: (original, info)},
            remove_features=[LATENT_KEY],
            output_dir=first,
            repo_id=output_repo_id,
        )
        out = dataset_tools.add_features(
            moved, {LATENT_KEY: (latents, latent_info)}, output_dir=staging, repo_id=output_repo_id
        )
        shutil.rmtree(first)
    else:
        out = dataset_tools.add_features(
            source, {LATENT_KEY: (latents, latent_info)}, output_dir=staging, repo_id=output_repo_id
        )
    dataset_tools.recompute_stats(out)
