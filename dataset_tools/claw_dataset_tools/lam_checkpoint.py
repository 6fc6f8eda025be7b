"""The LAM checkpoint claw-relabel reads: its files (local folder or Hub), identity (sha256, config), policy."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from .relabel_errors import RelabelError


def resolve_checkpoint_file(path: str, filename: str, revision: str | None = None) -> Path:
    """A file of a checkpoint given as a local folder or a Hub repo id (cache only when offline)."""
    if Path(path).is_dir():
        file = Path(path) / filename
        if not file.is_file():
            raise RelabelError(
                f"--policy.path={path}: no {filename} in that folder (expected a pretrained_model folder)"
            )
        return file
    from huggingface_hub import hf_hub_download

    try:
        return Path(hf_hub_download(repo_id=path, filename=filename, revision=revision))
    except Exception as e:  # noqa: BLE001  (hub errors come in many types; all mean "not found")
        raise RelabelError(
            f"--policy.path={path} is neither a local folder nor a Hub model with {filename} ({type(e).__name__}: {e}). "
            "Pass the claw run's checkpoints/last/pretrained_model folder."
        ) from e


def checkpoint_identity(path: str, revision: str | None = None) -> dict:
    """What the output records about the LAM: where it came from, the weights' sha256, its config."""
    weights = resolve_checkpoint_file(path, "model.safetensors", revision)
    config = json.loads(resolve_checkpoint_file(path, "config.json", revision).read_text())
    digest = hashlib.sha256()
    with open(weights, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {
        "path": str(Path(path).resolve()) if Path(path).is_dir() else path,
        "source": "local" if Path(path).is_dir() else "hub",
        "revision": revision,
        "sha256": digest.hexdigest(),
        "config": config,
    }


def load_lam(path: str, device: torch.device, revision: str | None = None):
    """The `claw` policy of `path` in eval mode; refuses other policy types with the fix."""
    import lerobot_policy_claw  # noqa: F401  (registers the claw types)
    from lerobot.policies.factory import get_policy_class

    config = json.loads(resolve_checkpoint_file(path, "config.json", revision).read_text())
    if config.get("type") != "claw":
        raise RelabelError(
            f"--policy.path={path} is a {config.get('type')!r} checkpoint; claw-relabel needs a `claw` latent action "
            "model (trained with `lerobot-train --policy.type=claw` on action-free video)."
        )
    policy = get_policy_class("claw").from_pretrained(path, revision=revision)
    policy.to(device)
    policy.eval()
    return policy
