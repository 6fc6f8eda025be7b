"""The LAM baselines beside CLAW (`--policy.objective=lapo|adaworld`): the VQ and β-VAE bottlenecks,
the deterministic FDM, CLAW's default loss unchanged, and lerobot-train / claw-relabel /
claw-diagnose on a LAPO and an AdaWorld (stage 1 -> frozen-LAM stage 2) checkpoint."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from conftest import run_cli
from lerobot.configs.types import FeatureType, PolicyFeature
from safetensors.torch import load_file
from tiny_policies import TINY_CLAW_FLAGS, TINY_CLAW_KW

from lerobot_claw import LatentActionModel, UViT
from lerobot_claw.fdm import DeterministicFDM
from lerobot_claw.vae_lam import VariationalLAM
from lerobot_claw.vq import QuantizedLAM, VectorQuantizer
from lerobot_policy_claw.claw.configuration_claw import ClawConfig, ClawConfigError
from lerobot_policy_claw.claw.modeling_claw import ClawPolicy

CAMERA = "observation.images.front"
FEATURES = {CAMERA: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 32, 32))}

# CLAW's training loss (loss, loss_cond, loss_zonly) over 3 AdamW steps, computed by the code before
# the baselines existed (commit 6dd3dc8, /tmp copy of the package first on PYTHONPATH), adversarial
# and No-Adv.: the default objective must reproduce it.
GOLDEN = {
    True: [
        (1.9722834825515747, 0.9861417412757874, 0.9861417412757874),
        (1.9789938926696777, 0.9884571433067322, 0.9905368089675903),
        (1.9148433208465576, 0.9553432464599609, 0.9595000147819519),
    ],
    False: [
        (0.9861417412757874, 0.9861417412757874, 0.9861417412757874),
        (0.9879872798919678, 0.9879872798919678, 0.9901959896087646),
        (0.9552421569824219, 0.9552421569824219, 0.9598153233528137),
    ],
}


@pytest.mark.parametrize("adversarial", [True, False])
def test_claw_default_training_loss_is_unchanged(adversarial):
    cfg = ClawConfig(**TINY_CLAW_KW, adversarial=adversarial, num_action_tokens=2, diagnostics_freq=0,
                     input_features=FEATURES)  # fmt: skip
    assert cfg.objective == "claw" and cfg.adversarial_pass == adversarial and not cfg.deterministic_world_model
    torch.manual_seed(0)
    policy = ClawPolicy(cfg)
    opt = torch.optim.AdamW(policy.get_optim_params(), lr=1e-2)
    frames = torch.rand(3, 3, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    torch.manual_seed(2)
    got = []
    for _ in range(3):
        loss, logs = policy.forward({CAMERA: frames})
        opt.zero_grad()
        loss.backward()
        opt.step()
        policy.update()
        got.append((float(loss.detach()), logs["loss_cond"], logs["loss_zonly"]))
    np.testing.assert_allclose(np.array(got), np.array(GOLDEN[adversarial]), rtol=1e-6)


def test_vq_codes_are_codebook_entries_with_a_straight_through_gradient():
    torch.manual_seed(0)
    vq = VectorQuantizer(latent_dim=8, groups=2, codebook_size=5, commitment=0.05, decay=0.9)
    h = torch.randn(6, 8, requires_grad=True)
    for mode in (False, True):
        vq.train(mode)
        before = vq.codebook.clone()
        z, aux = vq(h)
        codes = before[torch.arange(2)[None, :], aux["indices"]].flatten(1)  # codes before the update
        assert torch.equal(z.detach(), codes)
        # Each code is the nearest entry of its group's codebook.
        x = h.detach().view(6, 2, 4)
        nearest = torch.cdist(x.transpose(0, 1), before).argmin(-1).transpose(0, 1)
        assert torch.equal(aux["indices"], nearest)
        assert torch.equal(vq.codebook, before) != mode  # the EMA moves the codebook in training only
        assert aux["loss"].item() == pytest.approx(0.05 * float(((h.detach() - codes) ** 2).mean()), rel=1e-5)
    w = torch.randn(6, 8)
    h.grad = None
    z, aux = vq(h)
    (z * w).sum().backward()
    assert torch.equal(h.grad, w)  # straight through: dz/dh = I
    # The commitment term pulls h towards its code: gradient 2·0.05·(h - q)/numel.
    h.grad = None
    z, aux = vq(h)
    aux["loss"].backward()
    assert torch.allclose(h.grad, 0.1 * (h.detach() - z.detach()) / h.numel(), atol=1e-7)


def test_vq_ema_moves_a_used_code_to_the_mean_of_its_inputs():
    vq = VectorQuantizer(latent_dim=2, groups=1, codebook_size=4, decay=0.5)
    vq.codebook.copy_(torch.tensor([[[0.5, 0.5], [-2.0, 0.0], [0.0, -2.0], [-2.0, -2.0]]]))
    vq.train()
    h = torch.tensor([[1.0, 1.0], [1.2, 0.8]])
    for _ in range(5):
        _, aux = vq(h)
    used = aux["indices"][0, 0]
    assert used == 0
    assert torch.equal(vq.codebook[0, 1:], torch.tensor([[-2.0, 0.0], [0.0, -2.0], [-2.0, -2.0]]))  # unused: kept
    assert torch.allclose(vq.codebook[0, used], h.mean(0), atol=1e-4)
    assert (aux["indices"] == used).all()


def tiny_fdm(lam: torch.nn.Module) -> DeterministicFDM:
    wm = UViT(image_size=16, patch_size=4, dim=32, depth=2, heads=2, latent_dim=lam.latent_dim, max_actions=2)
    return DeterministicFDM(lam, wm)


def tiny_encoder(latent_dim: int) -> LatentActionModel:
    return LatentActionModel(image_size=16, patch_size=4, dim=32, depth=1, heads=2, latent_dim=latent_dim)


def test_lapo_gradient_reaches_the_encoder_through_the_quantiser_and_the_loss_falls():
    torch.manual_seed(0)
    model = tiny_fdm(QuantizedLAM(tiny_encoder(8), VectorQuantizer(8, 2, 16)))
    clips = torch.rand(4, 3, 3, 16, 16) * 2 - 1
    # The U-ViT's output layer starts at zero (its output then ignores z); give it weights first.
    torch.nn.init.normal_(model.world_model.decoder_pred.weight, std=0.02)
    out = model.training_loss(clips)
    assert math.isnan(float(out["loss_zonly"])) and float(out["loss_latent"]) > 0
    out["loss_cond"].backward()  # the FDM's loss alone: through the codes, only the straight-through path
    enc = [p.grad for p in model.lam.encoder.parameters() if p.grad is not None]
    assert enc and any(float(g.abs().sum()) > 0 for g in enc)
    head = model.lam.encoder.head[-1].weight.grad
    assert head is not None and float(head.abs().sum()) > 0
    # Trivially learnable: fit 4 fixed clips.
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    first = None
    for _ in range(30):
        loss = model.training_loss(clips)["loss_cond"]
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        model.training_loss(clips)["loss"].backward()
        opt.step()
    assert float(model.training_loss(clips)["loss_cond"].detach()) < 0.7 * first
    # Deterministic prediction: noise, generator and steps do not matter.
    model.eval()
    z = model.encode(clips)
    a = model.predict(clips[:, 0], z, num_steps=3, generator=torch.Generator().manual_seed(0))
    b = model.predict(clips[:, 0], z, num_steps=50, noise=torch.randn(4, 2, 3, 16, 16))
    assert torch.equal(a, b)


def test_beta_vae_lam_kl_term_and_mean_at_inference():
    torch.manual_seed(0)
    lam = VariationalLAM(tiny_encoder(2 * 6), beta=0.5)
    prev, nxt = torch.rand(5, 3, 16, 16), torch.rand(5, 3, 16, 16)
    mean, logvar = lam.posterior(prev, nxt)
    lam.train()
    z = lam(prev, nxt)
    assert not torch.allclose(z, mean)  # a reparameterised sample
    q = torch.distributions.Normal(mean, torch.exp(0.5 * logvar))
    p = torch.distributions.Normal(torch.zeros_like(mean), torch.ones_like(mean))
    kl = torch.distributions.kl_divergence(q, p).sum(-1).mean()
    assert float(lam.last_aux["kl"]) == pytest.approx(float(kl), rel=1e-5)
    assert float(lam.last_aux["loss"]) == pytest.approx(0.5 * float(kl), rel=1e-5)
    lam.eval()
    assert torch.equal(lam(prev, nxt), mean)
    lam.train()
    lam.frozen = True
    assert torch.equal(lam(prev, nxt), mean)
    # Stage 1: the KL term is part of the FDM loss.
    model = tiny_fdm(VariationalLAM(tiny_encoder(12), beta=0.5))
    out = model.training_loss(torch.rand(2, 3, 3, 16, 16) * 2 - 1)
    assert float(out["loss"]) == pytest.approx(float(out["loss_cond"] + out["loss_latent"]), rel=1e-6)
    assert float(out["kl"]) > 0


def test_baseline_config_errors():
    with pytest.raises(ClawConfigError, match="objective"):
        ClawConfig(**TINY_CLAW_KW, objective="genie", input_features=FEATURES)
    with pytest.raises(ClawConfigError, match="lam_path"):
        ClawConfig(**TINY_CLAW_KW, lam_path="/x", input_features=FEATURES)
    with pytest.raises(ClawConfigError, match="vq_groups"):
        ClawConfig(**TINY_CLAW_KW, objective="lapo", vq_groups=5, input_features=FEATURES)
    cfg = ClawConfig(**TINY_CLAW_KW, objective="adaworld", adaworld_stage=2, input_features=FEATURES)
    with pytest.raises(ClawConfigError, match="lam_path"):
        ClawPolicy(cfg)
    assert ClawConfig(**TINY_CLAW_KW, objective="adaworld", lam_path="/x", input_features=FEATURES).adaworld_stage == 2


# lerobot-train / claw-relabel / claw-diagnose on the baselines.

TRAIN_FLAGS = [
    *TINY_CLAW_FLAGS,
    "--policy.image_size=16",
    "--policy.num_action_tokens=2",
    "--policy.diagnostics_freq=2",
    "--policy.diagnostics_num_steps=2",
    "--policy.device=cpu",
    "--wandb.enable=false",
    "--num_workers=0",
    "--batch_size=4",
    "--log_freq=1",
    "--save_freq=2",
]


def train(dataset, out: Path, steps: int, *flags: str) -> Path:
    repo_id, root = dataset
    if not (out / "checkpoints" / f"{steps:06d}" / "pretrained_model" / "model.safetensors").is_file():
        shutil.rmtree(out, ignore_errors=True)
        proc = run_cli(
            ["lerobot-train", "--policy.type=claw", *TRAIN_FLAGS, *flags, f"--dataset.repo_id={repo_id}",
             f"--dataset.root={root}", "--dataset.video_backend=pyav", f"--steps={steps}", f"--output_dir={out}"],
            timeout=600,
        )  # fmt: skip
        (out / "train.log").write_text(proc.stdout + proc.stderr)
    return out / "checkpoints"


def weights(ckpt: Path, step: int) -> dict[str, torch.Tensor]:
    return load_file(str(ckpt / f"{step:06d}" / "pretrained_model" / "model.safetensors"))


def changed(a: dict, b: dict, prefix: str) -> bool:
    keys = [k for k in a if k.startswith(prefix) and a[k].is_floating_point()]
    assert keys, prefix
    return any(not torch.equal(a[k], b[k]) for k in keys)


@pytest.fixture(scope="module")
def lapo_run(tmp_path_factory, block_world_dataset):
    return train(block_world_dataset, tmp_path_factory.mktemp("lapo") / "run", 4, "--policy.objective=lapo")


@pytest.fixture(scope="module")
def adaworld_runs(tmp_path_factory, block_world_dataset):
    base = tmp_path_factory.mktemp("adaworld")
    stage1 = train(block_world_dataset, base / "stage1", 2, "--policy.objective=adaworld")
    lam = stage1 / "000002" / "pretrained_model"
    stage2 = train(block_world_dataset, base / "stage2", 4, "--policy.objective=adaworld", f"--policy.lam_path={lam}")
    return stage1, stage2


@pytest.mark.slow
def test_lerobot_train_lapo_updates_encoder_world_model_and_codebook(lapo_run):
    a, b = weights(lapo_run, 2), weights(lapo_run, 4)
    assert changed(a, b, "model.lam.encoder.") and changed(a, b, "model.world_model.")
    assert not torch.equal(a["model.lam.quantizer.codebook"], b["model.lam.quantizer.codebook"])  # EMA
    config = json.loads((lapo_run / "000004" / "pretrained_model" / "config.json").read_text())
    assert config["objective"] == "lapo" and config["vq_codebook_size"] == 64
    log = (lapo_run.parent / "train.log").read_text()
    assert "loss_latent:" in log and "perplexity:" in log and "loss_zonly" not in log


@pytest.mark.slow
def test_lerobot_train_adaworld_stage2_keeps_the_stage1_lam_bit_identical(adaworld_runs):
    stage1, stage2 = adaworld_runs
    lam = weights(stage1, 2)
    s2a, s2b = weights(stage2, 2), weights(stage2, 4)
    lam_keys = [k for k in lam if k.startswith("model.lam.")]
    assert lam_keys
    for k in lam_keys:
        assert torch.equal(lam[k], s2a[k]) and torch.equal(lam[k], s2b[k]), k
    assert changed(s2a, s2b, "model.world_model.")
    assert changed(weights(stage1, 2), s2b, "model.world_model.")  # a fresh diffusion world model
    log = (stage2.parent / "train.log").read_text()
    assert "loss_zonly:" in log and "kl:" not in log  # stage 2: diffusion, No-Adv, LAM frozen
    assert "kl:" in (stage1.parent / "train.log").read_text()


def relabelled(root: Path) -> np.ndarray:
    files = sorted((root / "data").glob("*/*.parquet"))
    return np.stack(pd.concat([pd.read_parquet(f) for f in files])["action"].to_numpy())


@pytest.mark.slow
def test_relabel_and_diagnose_on_lapo_and_adaworld(tmp_path, lapo_run, adaworld_runs, block_world_dataset):
    repo_id, root = block_world_dataset
    for name, ckpt in (("lapo", lapo_run / "000004"), ("adaworld", adaworld_runs[1] / "000004")):
        model_dir = ckpt / "pretrained_model"
        out = tmp_path / f"relabelled_{name}"
        run_cli(
            ["claw-relabel", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--policy.path={model_dir}",
             f"--output_repo_id=local/{name}", f"--output_root={out}", "--device=cpu", "--num_workers=0",
             "--batch_size=16"],
            timeout=600,
        )  # fmt: skip
        z = relabelled(out)
        assert z.shape == (4 * 24, 32) and np.isfinite(z).all()
        meta = json.loads((out / "meta" / "claw_relabel.json").read_text())
        assert meta["objective"] == name and meta["latent_unit_norm"] is False
        policy = ClawPolicy.from_pretrained(str(model_dir))
        if name == "lapo":  # every latent is a pair of codebook entries
            codebook = policy.model.lam.quantizer.codebook  # (G, K, d)
            for g in range(2):
                part = torch.from_numpy(z[:, 16 * g : 16 * (g + 1)])
                # Exact distances: cdist's default matmul form (|x|² + |y|² − 2x·y) is off by ~1e-3
                # for entries of norm ~2.5, which failed this check on exact codes.
                dist = torch.cdist(part, codebook[g], compute_mode="donot_use_mm_for_euclid_dist")
                assert (dist.min(-1).values < 1e-5).all()
        else:  # the frozen LAM's posterior means
            assert policy.model.lam.frozen and not any(p.requires_grad for p in policy.model.lam.parameters())
        meters = tmp_path / f"{name}.json"
        run_cli(
            ["claw-diagnose", f"--policy.path={model_dir}", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
             "--dataset.video_backend=pyav", "--num_samples=4", "--num_steps=2", "--batch_size=4", f"--output={meters}"],
            timeout=600,
        )  # fmt: skip
        result = json.loads(meters.read_text())
        for key in ("psnr_rollout", "psnr_random", "delta_psnr", "psnr_copy_first", "latent_effective_rank"):
            assert math.isfinite(result[key]), (name, key)
        assert math.isnan(result["leakage_psnr"]) == (name == "lapo")
