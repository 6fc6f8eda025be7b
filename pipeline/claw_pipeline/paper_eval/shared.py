"""What every `claw-paper-eval` table shares: the usage error, the recording and training command
lines, and the run file that pins one output folder to one table and one set of sizes.

A table package (`table7/`, ...) builds its stage list from public commands on the common
`StageRunner`; the stage checks are `claw_pipeline.common.checks`.
"""

import json
from pathlib import Path
from typing import Any

from claw_pipeline.common.stages import cli

RUN_FILE = "paper_eval_run.json"


def record_command(env: str, mode: str, repo: str, root: Path, episodes: int, seed: int, *extra: str) -> list[str]:
    """`claw-record-env` of `episodes` episodes (episode i from seed `seed` + i) into `root`."""
    return [cli("claw-record-env"), f"--env={env}", f"--mode={mode}", *extra, f"--episodes={episodes}",
            f"--seed={seed}", f"--repo_id={repo}", f"--root={root}"]


def train_options(out: Path, steps: int, batch: int, seed: int, device: str) -> list[str]:
    """The `lerobot-train` options every table's training shares: one checkpoint at the end, no Hub, no W&B."""
    return [f"--output_dir={out}", f"--steps={steps}", f"--batch_size={batch}", f"--save_freq={steps}",
            f"--log_freq={max(1, min(100, steps // 10))}", "--num_workers=0", f"--seed={seed}",
            f"--policy.device={device}", "--policy.push_to_hub=false", "--wandb.enable=false"]


def lam_run_flags(run: str, rows: dict[str, tuple[str, ...]], adaworld_s1_ckpt: Path | None = None) -> list[str]:
    """The policy flags of one training run: a row's own, or AdaWorld's two stages (`adaworld_s1`, the
    β-VAE LAM with its deterministic decoder; `adaworld`, the diffusion world model on that frozen LAM)."""
    if run == "adaworld_s1":
        return list(rows["adaworld"])
    if run == "adaworld":
        return [*rows["adaworld"], f"--policy.lam_path={adaworld_s1_ckpt}"]
    return list(rows[run])


class UsageError(ValueError):
    """A bad flag: printed as `claw-paper-eval: error: ...`, exit 2."""


def refuse_flags(cfg, names, table: int, hint: str = "") -> None:
    """Flags of other tables that this one has no use for are a usage error, not silently ignored."""
    given = [f"--{n}" for n in names if getattr(cfg, n, None) not in (None, [])]
    if given:
        raise UsageError(f"{', '.join(given)}: not a setting of --table={table}{hint}; drop it")


def load_preset(get_preset, name: str):
    """`get_preset(name)`, with an unknown name a usage error rather than a traceback."""
    try:
        return get_preset(name)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def select_envs(given, known) -> list[str]:
    """`--envs`: a non-empty subset of the table's environments, each once (default: all of them)."""
    envs = list(given) if given else list(known)
    if any(e not in known for e in envs) or len(set(envs)) != len(envs):
        raise UsageError(f"--envs={envs}: give a non-empty subset of {list(known)}, each once")
    return envs


def require_positive(preset, names) -> None:
    """Every named size of the resolved preset is at least 1, or the flag that set it is a usage error."""
    for name in names:
        if getattr(preset, name) < 1:
            raise UsageError(f"--{name}={getattr(preset, name)} must be at least 1")


def check_run_file(root: Path, settings: dict[str, Any]) -> None:
    """A folder belongs to one table and one set of sizes: refuse to mix (more --envs is fine)."""
    path = root / RUN_FILE
    if path.is_file():
        before = json.loads(path.read_text())
        diff = {k: (before.get(k), v) for k, v in settings.items() if before.get(k) != v}
        if diff:
            raise UsageError(f"{root} holds a run with other settings ({diff}, before → now); "
                             "use a new --output_dir or the same flags")
    else:
        root.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(settings, indent=2))
