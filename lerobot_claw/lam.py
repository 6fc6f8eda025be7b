"""Latent action model (paper §3, supplement §A.1): a ViT inverse-dynamics encoder (o_i, o_{i+1}) -> z_i.

Both frames are cut into patches and embedded by one linear layer; a spatial positional embedding is
shared by the two frames (so the same location lines up across time) and a temporal embedding tells
them apart. A learnable action token is prepended, the sequence runs through pre-norm ViT blocks,
and the action token's output goes through an MLP to `latent_dim` and is ℓ2-normalised.

`tokens="fusion"` (an option, not the paper's layout) embeds each patch location once, from the
two frames' patches and their difference (3·C channels): a token then sees the motion at its place
directly, where the paper's separate tokens must first find their twin in the other frame by
attention. At CPU scale a supervised read-out of the true action learns an order of magnitude
faster with it (docs/log/2026-12-16-latent-action-recipe.md, "Latents that carry the action").
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .transformer import Block, check_image_geometry, init_transformer, patchify

LAM_TOKENS = ("separate", "fusion")
LATENT_NORMS = ("l2", "batch_l2")


class LatentActionModel(nn.Module):
    def __init__(
        self,
        image_size: int = 64,
        patch_size: int = 4,
        in_channels: int = 3,
        dim: int = 512,
        depth: int = 8,
        heads: int = 8,
        mlp_ratio: float = 4.0,
        latent_dim: int = 32,
        init: str = "mimetic",
        tokens: str = "separate",
        latent_norm: str = "l2",
        spatial_position: bool = True,
    ):
        """`init`: "mimetic" (xavier linears, mimetic attention, unit-scale spatial embedding) or
        "vit" (truncated-normal 0.02 everywhere); see `transformer.init_transformer`.
        `tokens`: "separate" (the paper: one token per patch and frame) or "fusion" (one token per
        patch location from both frames and their difference).
        `latent_norm`: "l2" (the paper: z = h / ‖h‖) or "batch_l2" (an option: h is first
        standardised per dimension over the batch, BatchNorm without affine, then ℓ2-normalised).
        The batch step makes a collapsed z (every latent the same direction) impossible, so the
        adversary cannot win by emptying z; it can only decide what z's spread encodes.
        `spatial_position=False` (an option; the paper's ViT has one) leaves the spatial positional
        embedding out: the LAM is then a function of the *set* of its patch tokens, so it can read
        how things move at each place but not where the place is, and a z that encodes the next
        absolute position of the arm is much harder to form."""
        super().__init__()
        if tokens not in LAM_TOKENS:
            raise ValueError(f"LAM tokens must be one of {LAM_TOKENS}, got {tokens!r}")
        self.tokens = tokens
        check_image_geometry(image_size, patch_size)
        self.image_size, self.patch_size, self.in_channels = image_size, patch_size, in_channels
        self.latent_dim = latent_dim
        self.num_patches = (image_size // patch_size) ** 2
        self.spatial_position = spatial_position
        fused = 3 if tokens == "fusion" else 1
        self.patch_embed = nn.Linear(patch_size * patch_size * in_channels * fused, dim)
        self.pos_spatial = nn.Parameter(torch.zeros(1, 1, self.num_patches, dim))
        # Frame index embedding; the fused layout has one token per place, so nothing to tell apart.
        self.pos_temporal = nn.Parameter(torch.zeros(1, 2 if tokens == "separate" else 1, 1, dim))
        self.action_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.blocks = nn.ModuleList(Block(dim, heads, mlp_ratio) for _ in range(depth))
        self.norm = nn.LayerNorm(dim)
        self.head = nn.Sequential(
            nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, latent_dim)
        )
        if latent_norm not in LATENT_NORMS:
            raise ValueError(f"LAM latent_norm must be one of {LATENT_NORMS}, got {latent_norm!r}")
        self.batch_norm = nn.BatchNorm1d(latent_dim, affine=False) if latent_norm == "batch_l2" else None
        tables = [self.pos_spatial, self.pos_temporal, self.action_token]
        init_transformer(self, list(self.blocks), tables, self.pos_spatial, init)

    def forward(self, o_prev: Tensor, o_next: Tensor) -> Tensor:
        """(B, C, H, W) x2 in [-1, 1] -> (B, latent_dim) with unit ℓ2 norm."""
        z = self.embed(o_prev, o_next)
        if self.batch_norm is not None:
            z = self.batch_norm(z.float())
        # Normalise in fp32 so unit norm holds to fp32 precision under bf16 autocast too.
        return F.normalize(z.float(), dim=-1)

    def embed(self, o_prev: Tensor, o_next: Tensor) -> Tensor:
        """The head's output before any normalisation, (B, latent_dim): what the baselines' bottlenecks
        (vq.py, vae_lam.py) quantise or read as mean and log-variance."""
        if o_prev.shape != o_next.shape:
            raise ValueError(
                f"LAM frames must have the same shape, got {tuple(o_prev.shape)} and {tuple(o_next.shape)}"
            )
        expected = (self.in_channels, self.image_size, self.image_size)
        if tuple(o_prev.shape[1:]) != expected:
            raise ValueError(
                f"LAM expects frames of shape (B, {expected}), got {tuple(o_prev.shape)}; resize first"
            )
        b = o_prev.shape[0]
        if self.tokens == "fusion":
            frames = torch.cat([o_prev, o_next, o_next - o_prev], dim=1)[:, None]  # (B, 1, 3C, H, W)
        else:
            frames = torch.stack([o_prev, o_next], dim=1)  # (B, 2, C, H, W)
        x = self.patch_embed(patchify(frames, self.patch_size))  # (B, 2 or 1, N, D)
        # Cast the fp32 embeddings to the activation dtype so the residual stream stays bf16 under autocast.
        pos = self.pos_spatial + self.pos_temporal if self.spatial_position else self.pos_temporal
        x = x + pos.to(x.dtype)
        x = x.flatten(1, 2)  # (B, 2N or N, D)
        x = torch.cat([self.action_token.expand(b, -1, -1).to(x.dtype), x], dim=1)  # (B, 1 + 2N or 1 + N, D)
        for block in self.blocks:
            x = block(x)
        return self.head(self.norm(x[:, 0]))  # (B, latent_dim)
