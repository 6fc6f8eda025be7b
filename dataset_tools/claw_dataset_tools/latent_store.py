"""claw-relabel's work directory: finished windows' latents as side files, and the run's manifest."""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

import numpy as np

from .relabel_errors import RelabelError

MANIFEST = "manifest.json"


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
