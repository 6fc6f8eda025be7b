"""Dataset steps more than one command runs: LeRobot's merge command line, and the play's robot-type
label made one so that LeRobot's merge accepts the two embodiments."""

import json
from pathlib import Path

from claw_pipeline.common.stages import cli


def merge_command(out: tuple[str, Path], sources: list[tuple[str, Path]]) -> list[str]:
    """`lerobot-edit-dataset` merging `sources` ((repo_id, root) pairs) into `out`."""
    repos = ",".join(r for r, _ in sources)
    roots = ",".join(str(r) for _, r in sources)
    return [cli("lerobot-edit-dataset"), f"--new_repo_id={out[0]}", f"--new_root={out[1]}",
            "--operation.type=merge", f"--operation.repo_ids=[{repos}]", f"--operation.roots=[{roots}]"]


def same_robot_type(roots: list[Path], name: str) -> None:
    """LeRobot's merge refuses datasets whose `robot_type` differs, and claw-sim-record tags play with
    its embodiment (ur5e / hand). Play is image-only, so the tag is only a label: give both one name
    (the embodiment stays in each episode's task text `play <embodiment>`)."""
    infos = [Path(r) / "meta" / "info.json" for r in roots]
    metas = [json.loads(p.read_text()) for p in infos]
    if len({m.get("robot_type") for m in metas}) > 1:
        for path, meta in zip(infos, metas, strict=True):
            meta["robot_type"] = name
            path.write_text(json.dumps(meta, indent=4))
