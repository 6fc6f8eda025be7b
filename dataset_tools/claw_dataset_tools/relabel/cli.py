"""claw-relabel: label a LeRobotDataset with CLAW latent actions, for `claw_act` pretraining.

Examples:

    # one process (bf16 autocast on a CUDA GPU that supports it, fp32 elsewhere)
    claw-relabel --dataset.repo_id=local/play --dataset.root=data/play \
        --policy.path=outputs/claw/checkpoints/last/pretrained_model \
        --output_repo_id=local/play_latents --output_root=data/play_latents

    # several GPUs (or CPU processes): each rank relabels a shard of episodes, rank 0 merges
    accelerate launch --multi_gpu --num_processes 4 $(which claw-relabel) --dataset.repo_id=... ...
    torchrun --standalone --nproc_per_node 2 $(which claw-relabel) --device=cpu ...

    # interrupted? run the same command again: finished windows are read back from
    # <output_root>.claw_relabel_work/ and only the rest is computed.

Then pretrain: `lerobot-train --policy.type=claw_act --dataset.repo_id=local/play_latents
--dataset.root=data/play_latents ...` (docs/reference/claw_act.md "The recipe", docs/reference/claw-relabel.md).
"""

import logging
import os
import signal
import sys
from dataclasses import dataclass, field

from lerobot.configs import parser

from claw_dataset_tools.relabel.job import relabel_dataset
from claw_dataset_tools.relabel.windows import RelabelError


@dataclass
class RelabelDatasetArgs:
    # Input dataset id (any string for a local dataset, e.g. local/play).
    repo_id: str = ""
    # Folder of the input dataset (the one holding meta/); default $HF_LEROBOT_HOME/<repo_id>.
    root: str | None = None
    # LeRobot video decoder: pyav or torchcodec (null = LeRobot's default).
    video_backend: str | None = "pyav"


@dataclass
class RelabelPolicyArgs:
    # claw checkpoint: a pretrained_model folder or a Hub repo id.
    path: str = ""
    # Hub revision of the checkpoint.
    revision: str | None = None


@dataclass
class RelabelConfig:
    dataset: RelabelDatasetArgs = field(default_factory=RelabelDatasetArgs)
    policy: RelabelPolicyArgs = field(default_factory=RelabelPolicyArgs)
    # Id of the relabelled dataset.
    output_repo_id: str = ""
    # Folder the relabelled dataset is written to (must not exist).
    output_root: str = ""
    # Camera to read; null = the checkpoint's image_key.
    camera_key: str | None = None
    # Frame pairs per LAM forward pass.
    batch_size: int = 256
    # auto (cuda:<local rank> if available, else cpu), cpu, cuda, cuda:N.
    device: str = "auto"
    # auto (bf16 autocast on CUDA with bf16 support, else fp32), bf16 or fp32.
    dtype: str = "auto"
    # DataLoader workers decoding video windows in parallel with inference (0 = in the main process).
    num_workers: int = 2
    # Pairs per decoded window: the resume granularity and the decoding unit.
    window: int = 256
    # Side files for resuming; default <output_root>.claw_relabel_work.
    work_dir: str | None = None
    # Latent pairs between side-file writes (what a crash can lose at most, per rank).
    save_every: int = 4096
    # Keep the side files after a successful run.
    keep_work_dir: bool = False


DEBUG_KILL_ENV = "CLAW_RELABEL_DEBUG_KILL"


def _debug_kill_hook():
    """Test hook: a real SIGKILL of this process right after its N-th side-file write.

    `CLAW_RELABEL_DEBUG_KILL=after_flushes=N` kills every process of the run that gets there;
    `after_flushes=N,rank=R` only rank R (the `RANK` that torchrun / accelerate set; 0 alone).
    """
    spec = os.environ.get(DEBUG_KILL_ENV)
    if not spec:
        return None
    fields = dict(piece.split("=", 1) for piece in spec.split(","))
    if "rank" in fields and fields["rank"] != os.environ.get("RANK", "0"):
        return None
    calls = []

    def kill_after(_pairs_saved: int) -> None:
        calls.append(1)
        if len(calls) == int(fields["after_flushes"]):
            sys.stdout.flush()
            sys.stderr.flush()
            os.kill(os.getpid(), signal.SIGKILL)

    return kill_after


def _required(value: str, flag: str) -> str:
    if not value:
        raise RelabelError(f"{flag} is required (see `claw-relabel --help`)")
    return value


@parser.wrap()
def relabel(cfg: RelabelConfig) -> None:
    """Parses the flags and runs `relabel_dataset`."""
    out = relabel_dataset(
        repo_id=_required(cfg.dataset.repo_id, "--dataset.repo_id"),
        root=cfg.dataset.root,
        policy_path=_required(cfg.policy.path, "--policy.path"),
        policy_revision=cfg.policy.revision,
        output_repo_id=_required(cfg.output_repo_id, "--output_repo_id"),
        output_root=_required(cfg.output_root, "--output_root"),
        camera_key=cfg.camera_key,
        batch_size=cfg.batch_size,
        device=cfg.device,
        dtype=cfg.dtype,
        num_workers=cfg.num_workers,
        window=cfg.window,
        video_backend=cfg.dataset.video_backend,
        work_dir=cfg.work_dir,
        keep_work_dir=cfg.keep_work_dir,
        save_every=cfg.save_every,
        on_flush=_debug_kill_hook(),
    )
    if out is not None:
        logging.info("claw-relabel: wrote %s", out)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    try:
        relabel()
    except RelabelError as e:
        print(f"claw-relabel: error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
