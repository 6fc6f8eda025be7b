"""Checkpoints saved by an earlier version of the plugin load and predict the same today.

`fixtures/policy_checkpoints.tar.xz` holds one small `pretrained_model` folder per policy type (CLAW with
the cpu recipe, LAPO, claw_act pretrain and fine-tune, claw_latent_bc), each with the inputs it was given
and the outputs it predicted when it was saved (`fixtures/make_policy_checkpoints.py`). Loading goes
through LeRobot's own entry points (the type string of `config.json`, `get_policy_class`,
`make_pre_post_processors(pretrained_path=...)`), as lerobot-eval and claw-relabel load them.
"""

from __future__ import annotations

import json
import tarfile
from pathlib import Path

import pytest
import torch
from fixtures.make_policy_checkpoints import ARCHIVE, predict
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from safetensors.torch import load_file

import lerobot_policy_claw  # noqa: F401  (registers the types, as the CLIs do)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    root = tmp_path_factory.mktemp("policy_checkpoints")
    with tarfile.open(ARCHIVE, "r:xz") as tar:
        tar.extractall(root, filter="data")
    return root, json.loads((root / "index.json").read_text())


@pytest.mark.parametrize("name", ["claw", "claw_lapo", "claw_act_pretrain", "claw_act_finetune", "claw_latent_bc"])
def test_saved_checkpoint_loads_and_predicts_the_same(checkpoints, name):
    root, index = checkpoints
    folder = root / name
    cfg = PreTrainedConfig.from_pretrained(folder)
    assert cfg.type == index[name]
    policy = get_policy_class(cfg.type).from_pretrained(folder, config=cfg)
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(folder))
    saved = load_file(folder / "expected.safetensors")
    inputs = {k.removeprefix("input."): v for k, v in saved.items() if k.startswith("input.")}
    expected = {k.removeprefix("output."): v for k, v in saved.items() if k.startswith("output.")}
    got = predict(policy, pre, post, cfg.type, inputs)
    assert set(got) == set(expected)
    for key, value in expected.items():
        torch.testing.assert_close(got[key], value, rtol=1e-5, atol=1e-5, msg=lambda m, k=key: f"{name} {k}: {m}")
