"""What the Rerun views share: reading dataset episodes, loading a `claw` checkpoint, images, PSNR."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

LATENT_KEY = "action"  # a relabelled dataset's `action` column is the 32-d CLAW latent (docs/architecture.md)
ORIGINAL_ACTION_KEY = "original_action"


def to_uint8_hwc(frames: torch.Tensor) -> np.ndarray:
    """(..., 3, H, W) float in [0, 1] → (..., H, W, 3) uint8, rounding like an 8-bit display does."""
    x = frames.detach().float().clamp(0, 1).mul(255).round().to(torch.uint8)
    return x.movedim(-3, -1).cpu().numpy()


def resize_frames(frames: torch.Tensor, size: int) -> torch.Tensor:
    """(N, 3, H, W) → (N, 3, size, size), bilinear with antialiasing (no-op at the same size)."""
    if frames.shape[-1] == size and frames.shape[-2] == size:
        return frames
    return F.interpolate(frames, size=(size, size), mode="bilinear", antialias=True, align_corners=False)


def psnr_uint8(pred: np.ndarray, target: np.ndarray) -> float:
    """PSNR in dB of two uint8 images (data range 255); inf for identical images."""
    mse = np.mean((pred.astype(np.float64) - target.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


@dataclass
class DatasetView:
    """A LeRobotDataset opened once, with per-episode frame ranges (global indices)."""

    repo_id: str
    root: Path
    camera_key: str | None = None

    def __post_init__(self):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        root = Path(self.root)
        if not (root / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"--dataset.root={root} is not a LeRobotDataset (no meta/info.json)")
        self.ds = LeRobotDataset(self.repo_id, root=root, video_backend="pyav")
        cams = self.ds.meta.camera_keys
        if not cams:
            raise ValueError(f"the dataset at {root} has no camera; claw-viz needs one")
        if self.camera_key is None or self.camera_key not in cams:
            self.camera_key = cams[0]
        eps = self.ds.meta.episodes
        self.ranges = list(zip(eps["dataset_from_index"], eps["dataset_to_index"], strict=True))
        self.fps = self.ds.fps
        self._columns = self.ds.hf_dataset.column_names

    @property
    def num_episodes(self) -> int:
        return len(self.ranges)

    def check_episode(self, ep: int, flag: str) -> None:
        if not 0 <= ep < self.num_episodes:
            raise ValueError(f"{flag}={ep} is out of range: {self.root} has episodes 0..{self.num_episodes - 1}")

    def has(self, key: str) -> bool:
        return key in self._columns

    def column(self, key: str, ep: int | None = None) -> np.ndarray:
        """A numeric column as an array (one episode or the whole dataset), without decoding video."""
        data = self.ds.hf_dataset.with_format("numpy")
        if ep is None:
            return np.asarray(data[key], dtype=np.float32)
        start, stop = self.ranges[ep]
        return np.asarray(data[start:stop][key], dtype=np.float32)

    def frame(self, index: int) -> torch.Tensor:
        """One camera frame (3, H, W) float in [0, 1] by global index."""
        return self.ds[int(index)][self.camera_key]

    def episode_frames(self, ep: int, start: int = 0, stop: int | None = None, stride: int = 1) -> torch.Tensor:
        """(T, 3, H, W) float [0, 1]: frames start, start+stride, ... of episode `ep`."""
        first, last = self.ranges[ep]
        idx = range(first + start, last if stop is None else min(last, first + stop), stride)
        return torch.stack([self.frame(i) for i in idx])

    def task(self, ep: int) -> str:
        first, _ = self.ranges[ep]
        return str(self.ds[int(first)].get("task", ""))


def relabel_info(root: str | Path) -> dict | None:
    """What claw-relabel recorded about a relabelled dataset (stride, latent key, LAM), or None."""
    path = Path(root) / "meta" / "claw_relabel.json"
    return json.loads(path.read_text()) if path.is_file() else None


def load_claw(path: str | Path, device: str = "cpu"):
    """A `claw` policy from a checkpoint folder or Hub id, in eval mode on `device`."""
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_policy_claw  # noqa: F401  (registers the types)

    cfg = PreTrainedConfig.from_pretrained(path)
    if cfg.type != "claw":
        raise ValueError(f"--claw_path={path} is a {cfg.type!r} checkpoint; it must be a `claw` checkpoint")
    from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

    policy = ClawPolicy.from_pretrained(path)
    return policy.to(device).eval()


def claw_stride(policy) -> int:
    return int(getattr(policy.config, "frame_stride", 1) or 1)


def claw_image_size(policy) -> int:
    return int(policy.config.image_size)
