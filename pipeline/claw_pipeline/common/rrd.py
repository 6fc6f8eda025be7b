"""Reading a `.rrd` recording back into plain Python (for tests, and to check what claw-viz wrote)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Entity:
    """What one entity path holds: static columns (single values) and time-ordered rows."""

    static: dict[str, Any] = field(default_factory=dict)
    rows: dict[str, list[Any]] = field(default_factory=dict)


def read_rrd(path: str | Path) -> dict[str, Entity]:
    """`{entity_path: Entity}` over every chunk of the recording; temporal rows are ordered by the
    entity's view timeline (step / frame_index / env_step / query / mpc_iteration)."""
    from rerun.experimental import RrdReader

    merged: dict[str, Entity] = {}
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        batch = chunk.to_record_batch().to_pydict()
        ent = merged.setdefault(str(chunk.entity_path), Entity())
        for name, values in batch.items():
            if name.startswith("rerun.controls"):
                continue
            if chunk.is_static:
                ent.static[name] = values[-1]
            else:
                ent.rows.setdefault(name, []).extend(values)
    for ent in merged.values():
        timeline = next((c for c in ("step", "frame_index", "env_step", "query", "mpc_iteration") if c in ent.rows), None)
        if timeline is not None and len({len(v) for v in ent.rows.values()}) == 1:
            order = np.argsort(np.asarray(ent.rows[timeline]), kind="stable")
            ent.rows = {k: [v[i] for i in order] for k, v in ent.rows.items()}
    return merged


def images(ent: Entity) -> list[np.ndarray]:
    """Every row of an `rr.Image` entity as (H, W, C) uint8 (raw, uncompressed images only)."""
    out = []
    for buf, fmt in zip(ent.rows["Image:buffer"], ent.rows["Image:format"], strict=True):
        fmt = fmt[0] if isinstance(fmt, list) else fmt
        buf = buf[0] if isinstance(buf, list) and buf and isinstance(buf[0], list) else buf
        out.append(np.asarray(buf, np.uint8).reshape(fmt["height"], fmt["width"], -1))
    return out


def scalars(ent: Entity) -> np.ndarray:
    """Every row of an `rr.Scalars` entity as a (rows, dims) float array."""
    return np.asarray(ent.rows["Scalars:scalars"], dtype=np.float64).reshape(len(ent.rows["Scalars:scalars"]), -1)


def blueprint_count(path: str | Path) -> int:
    """How many blueprint stores the file holds (claw-viz sends one per recording)."""
    from rerun.experimental import RrdReader

    return len(RrdReader(str(path)).blueprints())
