"""`claw-plan`'s latent → action table: every (o_i, o_{i+s}) pair of a dataset with true actions,
encoded by the checkpoint's LAM, stored with the s actions behind it (planning.LookupTable); the
nearest neighbour is cosine for CLAW's unit latents, euclidean for the baselines' (plan_latents.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from claw_pipeline.plan_latents import latent_space
from claw_pipeline.planning import LookupTable


def build_lookup(policy, cfg, env) -> LookupTable:
    """`cfg`: plan.LookupDatasetConfig; `env`: the PlanEnv whose actions the table must hold."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_policy_claw.action_probe import ACTION, encode_pairs, pair_starts, probe_columns
    from lerobot_policy_claw.processor_claw import make_claw_pre_post_processors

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
    latents, _, _ = encode_pairs(policy, preprocessor, dataset, starts, columns, stride, cfg.video_backend)
    actions = torch.as_tensor(columns[ACTION]).reshape(len(columns[ACTION]), -1)
    windows = torch.stack([actions[torch.as_tensor(starts + k)] for k in range(stride)], dim=1)  # (M, s, A)
    dtype = "int64" if env.discrete else "float32"
    metric = latent_space(policy).metric  # cosine on CLAW's sphere, euclidean for the baselines
    return LookupTable(latents=latents.float(), windows=windows.float(), dtype=dtype, metric=metric)
