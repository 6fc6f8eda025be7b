"""The latent → action table that claw-plan and claw-lookup-eval share: every (o_i, o_{i+s}) pair of a
dataset with true actions, encoded by the checkpoint's LAM, stored with the s actions behind it; the
nearest neighbour is cosine for CLAW's unit latents, euclidean for the baselines' (latent_spaces.py)."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from claw_pipeline.common.latent_spaces import latent_space
from lerobot_claw.planner import nearest_neighbour_actions


@dataclass
class LookupDatasetConfig:
    repo_id: str | None = None  # a dataset with the true `action` (claw-record-env --mode=lookup)
    root: Path | None = None
    video_backend: str = "pyav"
    max_pairs: int = 20000  # (o_i, o_{i+s}) pairs encoded at most, evenly subsampled


@dataclass
class LookupTable:
    latents: Tensor  # (M, d) as the LAM gives them (unit-norm for CLAW)
    windows: Tensor  # (M, s, A) the s real actions behind each latent
    dtype: str  # the dataset's action dtype
    metric: str = "cosine"  # nearest neighbour by cosine (CLAW's sphere) or euclidean (the baselines)

    def actions_for(self, latents: Tensor) -> np.ndarray:
        """(k, d) planned latents -> (k, s, A) real actions."""
        flat = self.windows.reshape(len(self.windows), -1)
        if self.metric == "euclidean":
            idx = torch.cdist(latents.cpu().float(), self.latents.float()).argmin(dim=-1)
            out = flat[idx]
        else:
            out = nearest_neighbour_actions(latents.cpu(), self.latents, flat)
        return out.reshape(len(latents), *self.windows.shape[1:]).numpy()


def build_lookup(policy, cfg, env) -> LookupTable:
    """`cfg`: a LookupDatasetConfig; `env`: the PlanEnv whose actions the table must hold."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_policy_claw.claw.processor_claw import make_claw_pre_post_processors
    from lerobot_policy_claw.diagnose.action_probe import (
        ACTION,
        encode_probe_pairs,
        pair_starts,
        probe_columns,
    )

    root = Path(cfg.root)
    record_hint = ("claw-sim-record --mode=play --record_actions=true" if env.name == "claw_ur5"
                   else f"claw-record-env --env={env.name} --mode=lookup")
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"--lookup_dataset.root={root} is not a LeRobotDataset (no {root / 'meta' / 'info.json'}); "
                                f"record one with {record_hint}")
    meta = LeRobotDatasetMetadata(cfg.repo_id, root=root)
    if ACTION not in meta.features:
        raise ValueError(f"--lookup_dataset.root={root} has no '{ACTION}' column ({root / 'meta' / 'info.json'} "
                         f"lists {sorted(meta.features)}); record a lookup set with {record_hint}")
    key = policy.image_key
    if key not in meta.camera_keys:
        raise ValueError(f"the checkpoint sees camera {key!r} but --lookup_dataset.root={root} has {meta.camera_keys}")
    feature = meta.features[ACTION]
    width = int(np.prod(feature["shape"]))
    want = 1 if env.discrete else env.action_dim
    if width != want or (env.discrete and not str(feature["dtype"]).startswith("int")):
        raise ValueError(f"--lookup_dataset.root={root}: its action is {feature['dtype']} {tuple(feature['shape'])}, "
                         f"but {env.name} takes " + ("one int64 action index" if env.discrete else f"{want}-d float actions")
                         + f"; use a lookup set recorded from {env.name} ({record_hint})")
    dataset = LeRobotDataset(cfg.repo_id, root=root, video_backend=cfg.video_backend)
    stride = int(policy.config.frame_stride)
    columns = probe_columns(dataset, ["episode_index", "frame_index", "timestamp", ACTION])
    starts = pair_starts(columns["episode_index"], columns["frame_index"], stride, cfg.max_pairs)
    if len(starts) == 0:
        raise ValueError(f"--lookup_dataset.root={root} has no pair of frames {stride} apart inside an episode")
    preprocessor, _ = make_claw_pre_post_processors(policy.config)
    latents, _, _ = encode_probe_pairs(policy, preprocessor, dataset, starts, columns, stride, cfg.video_backend)
    actions = torch.as_tensor(columns[ACTION]).reshape(len(columns[ACTION]), -1)
    windows = torch.stack([actions[torch.as_tensor(starts + k)] for k in range(stride)], dim=1)  # (M, s, A)
    dtype = "int64" if env.discrete else "float32"
    metric = latent_space(policy).metric  # cosine on CLAW's sphere, euclidean for the baselines
    return LookupTable(latents=latents.float(), windows=windows.float(), dtype=dtype, metric=metric)
