"""A command-line check that must run before LeRobot's parser: claw_act options on a non-claw_act checkpoint.

With `--policy.path=<dir or Hub id>` LeRobot takes the policy's config class from the checkpoint's
`config.json` and parses the other `--policy.*` flags against it (`TrainPipelineConfig.validate` →
`PreTrainedConfig.from_pretrained(path, cli_overrides)`). A plain `act` or a `claw` checkpoint
given with `--policy.stage=finetune` therefore stops in argparse with `unrecognized arguments:
--stage=finetune`, before any claw_act code could say what is wrong.

Every `lerobot-*` CLI imports this plugin at start-up (`register_third_party_plugins()`, the first
line of its `main()`, before the parser runs), so the plugin's `__init__` calls
`check_policy_path_overrides()`: when the running program is a `lerobot-*` CLI, `--policy.path` names
a checkpoint of another type and a claw_act-only field (`stage`, `freeze_backbone`, ...) is set, it
exits with a message that says what the checkpoint is, what the flag needs and the command that
works. Anything else (no such flags, a claw_act checkpoint, a path LeRobot cannot read either) is left
to LeRobot. Only the standard library, LeRobot's argument helpers and the config classes are used, so
the check costs nothing at start-up.
"""

from __future__ import annotations

import json
import shlex
import sys
from dataclasses import fields
from pathlib import Path

EXIT_CODE = 2  # argparse's code for a command-line error, which is what LeRobot would have exited with
PRETRAIN = "<claw_act pretrain run>/checkpoints/last/pretrained_model"


def claw_act_only_fields() -> set[str]:
    """Fields of `ClawActConfig` that LeRobot's `ACTConfig` lacks (`stage`, `freeze_backbone`, ...)."""
    from lerobot.policies.act.configuration_act import ACTConfig

    from lerobot_policy_claw.claw_act.configuration_claw_act import ClawActConfig

    return {f.name for f in fields(ClawActConfig)} - {f.name for f in fields(ACTConfig)}


def is_lerobot_cli(program: str) -> bool:
    """`lerobot-train`, `lerobot-eval`, ... as console scripts or as `python -m lerobot.scripts.lerobot_*`."""
    return Path(program).name.startswith(("lerobot-", "lerobot_"))


def checkpoint_config(path: str) -> dict | None:
    """The checkpoint's config.json (local folder or Hub id) as a dict, or None if it cannot be read."""
    try:
        if Path(path).is_dir():
            config_file = Path(path) / "config.json"
        else:
            from huggingface_hub import hf_hub_download

            config_file = Path(hf_hub_download(repo_id=path, filename="config.json"))
        config = json.loads(config_file.read_text())
        return config if isinstance(config, dict) else None
    except Exception:  # noqa: BLE001  (unreadable: LeRobot's own error is the right one)
        return None


def _flag_name(arg: str) -> str | None:
    """`--policy.stage=finetune` → `stage`; `--policy.lam.depth=6` → `lam`; anything else → None."""
    if not arg.startswith("--policy."):
        return None
    return arg.removeprefix("--policy.").split("=", 1)[0].split(".", 1)[0]


def without_flags(args: list[str], names: set[str]) -> list[str]:
    """`args` without the `--policy.<name>` flags in `names` (both `--f=v` and `--f v` forms)."""
    kept: list[str] = []
    skip_value = False
    for arg in args:
        if skip_value:
            skip_value = False
            if not arg.startswith("--"):
                continue
        if _flag_name(arg) in names:
            skip_value = "=" not in arg
            continue
        kept.append(arg)
    return kept


def mismatch_message(program: str, args: list[str], path: str, config: dict, flags: list[str]) -> str:
    """What was found, what the flags need, and the commands that work."""
    from lerobot.configs import parser

    ckpt_type = config.get("type")

    shown = ", ".join(f"--policy.{name}" for name in flags)
    stage = parser.parse_arg("policy.stage", args)
    # The user's other flags, kept in the suggested commands.
    rest = without_flags(args, set(flags) | {"path"})
    if stage == "scratch":
        needed = "--policy.stage=scratch starts from a fresh initialisation: --policy.type=claw_act, no path."
        claw_act_cmd = shlex.join([program, "--policy.type=claw_act", "--policy.stage=scratch", *rest])
    elif stage in (None, "finetune"):
        needed = (
            "--policy.stage=finetune needs a claw_act *pretrain* checkpoint (type 'claw_act', stage "
            "'pretrain', written by `lerobot-train --policy.type=claw_act` on a claw-relabel dataset)."
        )
        claw_act_cmd = shlex.join([program, f"--policy.path={PRETRAIN}", "--policy.stage=finetune", *rest])
    else:  # pretrain
        needed = f"--policy.stage={stage} starts claw_act: --policy.type=claw_act on a claw-relabel dataset."
        claw_act_cmd = shlex.join([program, "--policy.type=claw_act", f"--policy.stage={stage}", *rest])
    verb = "is a claw_act option" if len(flags) == 1 else "are claw_act options"
    if ckpt_type == "claw":
        found = "a CLAW latent action / world model checkpoint (type 'claw'), not a claw_act policy"
    elif ckpt_type == "act":
        found = "a plain LeRobot 'act' checkpoint, not a claw_act one"
    else:
        found = f"a {ckpt_type!r} checkpoint, not a claw_act one"
    lines = [
        f"{program}: error: --policy.path={path} is {found}; its config.json has no {shown}.",
        f"{shown} {verb} (with --policy.path LeRobot takes the config class from the checkpoint). {needed}",
    ]
    # LeRobot's own configs default to push_to_hub=True, which fails without a --policy.repo_id.
    hub_flag = []
    if config.get("push_to_hub") and not {"push_to_hub", "repo_id"} & {_flag_name(a) for a in args}:
        hub_flag = ["--policy.push_to_hub=false"]
    if ckpt_type == "claw":
        lines += [
            "A claw checkpoint labels action-free video with latent actions; the commands that work:",
            f"  1. claw-relabel --policy.path={path} --dataset.repo_id=<play> --dataset.root=<play dir> "
            "--output_repo_id=<play_latents> --output_root=<play_latents dir>",
            "  2. lerobot-train --policy.type=claw_act --dataset.repo_id=<play_latents> "
            "--dataset.root=<play_latents dir> --output_dir=<claw_act pretrain run>",
            f"  3. {claw_act_cmd}",
        ]
    else:
        lines += [
            "The commands that work:",
            f"  to train this {ckpt_type} checkpoint as it is, without {shown}: "
            + shlex.join([program, *without_flags(args, set(flags)), *hub_flag]),
            f"  to train claw_act instead: {claw_act_cmd}",
        ]
    lines.append("(docs/reference/claw_act.md, 'Checkpoint checks')")
    return "\n".join(lines)


def check_policy_path_overrides(argv: list[str] | None = None) -> None:
    """Exits with the claw_act message where LeRobot's parser would stop at an unrecognized `--stage`."""
    argv = sys.argv if argv is None else argv
    if not argv or not is_lerobot_cli(argv[0]):
        return
    from lerobot.configs import parser

    args = list(argv[1:])
    path = parser.parse_arg("policy.path", args)
    if not path:
        return
    given = {_flag_name(a) for a in args} - {None}
    flags = given & claw_act_only_fields()
    if not flags:
        return
    config = checkpoint_config(path)
    ckpt_type = None if config is None else config.get("type")
    if ckpt_type is None or ckpt_type == "claw_act":
        return
    try:  # another plugin's type that happens to have the same field names parses fine
        from lerobot.configs.policies import PreTrainedConfig

        flags -= {f.name for f in fields(PreTrainedConfig.get_choice_class(ckpt_type))}
    except Exception:  # noqa: BLE001  (unregistered type: LeRobot reports that itself)
        return
    if not flags:
        return
    print(mismatch_message(Path(argv[0]).name, args, path, config, sorted(flags)), file=sys.stderr)
    sys.exit(EXIT_CODE)
