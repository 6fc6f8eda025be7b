"""U-ViT diffusion world model (Bao et al. 2023) with the paper's structured causal mask.

Token sequence (paper §3.1): [t_τ, z_i..z_{i+c-1}, o_i patches, x_{i+1}..x_{i+c} noisy patches].
Time is a token (sinusoidal embedding -> MLP), latent actions are projected to the model width, and
frames share one patch embedding with a spatial positional embedding shared by all frames plus a
per-frame embedding (index 0 = o_i, j = target frame j). Long skips: in-blocks -> mid-block ->
out-blocks, each out-block fusing the mirrored in-block output by concat + linear. The output is
ε for every noisy patch, unpatchified and passed through a 3x3 conv as in U-ViT.

Mask (True = may attend), chosen so that target frame j depends only on (t, o_i, z_1..z_j, x_j):
  t          -> t
  action k   -> t, actions ≤ k
  o_i tokens -> t, o_i
  noisy j    -> t, actions ≤ j, o_i, noisy tokens of frame j
No token ever reads a later action or another target frame, so perturbing z_{k>j} or x_{k>j} leaves
frame j's output bit-for-bit unchanged. In the z-only pass (`cond=None`) the o_i tokens are left out
of the sequence entirely rather than masked, so nothing about o_i (not even its positional
embedding) reaches the other tokens and the pass is cheaper.

`action_conditioning="adaln"` (an option; the paper's in-context tokens stay the default) adds a
per-frame adaLN modulation (DiT's adaLN, zero-initialised so the network starts as the token-only
one): the tokens of target frame j are shifted, scaled and gated in every block by a projection of
z_j's embedding and the time token. That keeps the mask's rule (frame j depends on z_{≤j} only) and
gives z a multiplicative path into every target token instead of ~1/(2N + c) of its attention.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .transformer import (
    Block,
    attention,
    check_image_geometry,
    init_transformer,
    masked_softmax_,
    patchify,
    resolve_kernel,
    timestep_embedding,
    unpatchify,
)

ACTION_CONDITIONING = ("token", "adaln")


def structured_causal_mask(
    num_actions: int, num_patches: int, with_cond: bool, device: torch.device | str | None = None
) -> Tensor:
    """Boolean (L, L) attention mask for the sequence above, True = may attend.

    L = 1 + num_actions + (num_patches if with_cond) + num_actions * num_patches.
    """
    c, n = num_actions, num_patches
    # kind: 0 = time, 1 = action, 2 = o_i, 3 = noisy; idx: 1-based action / target-frame index.
    kinds = [torch.zeros(1, dtype=torch.long), torch.ones(c, dtype=torch.long)]
    idxs = [torch.zeros(1, dtype=torch.long), torch.arange(1, c + 1)]
    if with_cond:
        kinds.append(torch.full((n,), 2))
        idxs.append(torch.zeros(n, dtype=torch.long))
    kinds.append(torch.full((c * n,), 3))
    idxs.append(torch.arange(1, c + 1).repeat_interleave(n))
    kind, idx = torch.cat(kinds), torch.cat(idxs)
    qk, qi = kind[:, None], idx[:, None]
    kk, ki = kind[None, :], idx[None, :]
    to_time = kk == 0
    action_rows = (qk == 1) & (kk == 1) & (ki <= qi)
    cond_rows = (qk == 2) & (kk == 2)
    noisy_rows = (qk == 3) & ((kk == 2) | ((kk == 1) & (ki <= qi)) | ((kk == 3) & (ki == qi)))
    mask = to_time | action_rows | cond_rows | noisy_rows
    return mask.to(device) if device is not None else mask


class FrameBlockAttention:
    """Exact block-sparse form of the structured causal mask.

    The sequence is a prefix [t, z_1..z_c, (o_i)] of P tokens followed by c frames of N noisy tokens.
    Prefix rows only ever attend to the prefix, and frame j's rows attend to the prefix (actions
    masked to ≤ j) plus their own N tokens. So instead of one (L, L) mask over L = P + cN tokens, we
    run the prefix as a (P, P)-masked attention and the frames as a batch of c attentions over
    P + N keys each: the same softmax over the same allowed keys, in about a third of the FLOPs.
    """

    def __init__(self, num_actions: int, num_patches: int, with_cond: bool, device: torch.device):
        full = structured_causal_mask(num_actions, num_patches, with_cond, device)
        self.c, self.n = num_actions, num_patches
        self.p = 1 + num_actions + (num_patches if with_cond else 0)
        self.prefix_mask = full[: self.p, : self.p].contiguous()  # (P, P)
        # Row of the first token of each frame restricted to [prefix, own frame]: (c, 1, 1, P + N).
        rows = full[self.p :: num_patches, : self.p]  # (c, P)
        own = torch.ones(num_actions, num_patches, dtype=torch.bool, device=device)
        self.frame_mask = torch.cat([rows, own], dim=1)[:, None, None, :]
        # The same rule on the action keys only, shaped to broadcast over (B, c, H, N, c).
        self.action_mask = rows[:, 1 : 1 + num_actions][:, None, None, :].contiguous()  # (c, 1, 1, c)

    def __call__(self, q: Tensor, k: Tensor, v: Tensor) -> Tensor:
        b, h, _, d = q.shape
        p, c, n = self.p, self.c, self.n
        out_prefix = attention(q[:, :, :p], k[:, :, :p], v[:, :, :p], self.prefix_mask)

        def frames(x: Tensor) -> Tensor:  # (B, H, cN, D) -> (B*c, H, N, D)
            return x[:, :, p:].reshape(b, h, c, n, d).transpose(1, 2).reshape(b * c, h, n, d)

        def with_prefix(x: Tensor) -> Tensor:  # keys/values of frame j: [prefix, own frame] (B*c, H, P+N, D)
            prefix = x[:, None, :, :p].expand(b, c, h, p, d).reshape(b * c, h, p, d)
            return torch.cat([prefix, frames(x)], dim=2)

        qf, kf, vf = frames(q), with_prefix(k), with_prefix(v)
        if resolve_kernel(qf, kf, vf) == "matmul":
            # Only the c action-key columns are ever masked: fill that slice of the scores in place
            # instead of a masked_fill pass over the whole (B·c, H, N, P+N) tensor.
            def fill(x: Tensor) -> None:
                x.view(b, c, h, n, p + n)[..., 1 : 1 + c].masked_fill_(~self.action_mask, float("-inf"))

            scores = (qf * d**-0.5) @ kf.transpose(-1, -2)  # (B·c, H, N, P+N)
            out = masked_softmax_(scores, fill) @ vf
        else:
            out = attention(qf, kf, vf, self.frame_mask.repeat(b, 1, 1, 1))  # mask (B*c, 1, 1, P+N)
        out = out.reshape(b, c, h, n, d).transpose(1, 2).reshape(b, h, c * n, d)
        return torch.cat([out_prefix, out], dim=2)  # (B, H, L, D)


class UViT(nn.Module):
    def __init__(
        self,
        image_size: int = 64,
        patch_size: int = 4,
        in_channels: int = 3,
        dim: int = 512,
        depth: int = 12,
        heads: int = 8,
        mlp_ratio: float = 4.0,
        latent_dim: int = 32,
        max_actions: int = 4,
        final_conv: bool = True,
        attention: str = "structured",
        zero_init_output: bool = True,
        init: str = "mimetic",
        action_conditioning: str = "token",
    ):
        """`attention="structured"` runs the mask as block-sparse SDPA calls (FrameBlockAttention);
        "dense" runs one SDPA over the full sequence with `structured_causal_mask`. Same function,
        the first is ~3x cheaper in attention FLOPs.

        `zero_init_output` (default) zero-initialises the output projection `decoder_pred` and
        starts the final 3x3 conv as the identity (Dirac), as U-ViT/DiT zero-init their last layer:
        ε̂ starts at exactly 0 instead of a random field, so the net learns ε̂ ≈ x_t at high noise
        and the copy-from-o_i path within the first hundred steps instead of first unlearning the
        random head (experiments/probe_claw_learning.py, docs/log/2026-12-12-model-learning.md "Learning at CPU scale"). The
        output is then input-independent until the first optimizer step; tests that probe the
        wiring of an untrained net pass False.

        `init`: "mimetic" (default: xavier linears, mimetic attention, unit-scale spatial embedding)
        or "vit" (truncated-normal 0.02, U-ViT's own); see `transformer.init_transformer`.

        `action_conditioning`: "token" (the paper: in-context action tokens) or "adaln" (tokens plus
        the per-frame adaLN modulation described in the module docstring)."""
        super().__init__()
        if action_conditioning not in ACTION_CONDITIONING:
            raise ValueError(f"action_conditioning must be one of {ACTION_CONDITIONING}, got {action_conditioning!r}")
        self.action_conditioning = action_conditioning
        if attention not in ("structured", "dense"):
            raise ValueError(f"attention must be 'structured' or 'dense', got {attention!r}")
        self.attention = attention
        check_image_geometry(image_size, patch_size)
        if depth < 2 or depth % 2:
            raise ValueError(f"U-ViT depth must be an even number >= 2 (in/out halves), got {depth}")
        self.image_size, self.patch_size, self.in_channels = image_size, patch_size, in_channels
        self.dim, self.latent_dim, self.max_actions = dim, latent_dim, max_actions
        self.num_patches = (image_size // patch_size) ** 2
        patch_dim = patch_size * patch_size * in_channels
        self.patch_embed = nn.Linear(patch_dim, dim)
        self.time_embed = nn.Sequential(nn.Linear(dim, 4 * dim), nn.SiLU(), nn.Linear(4 * dim, dim))
        self.action_embed = nn.Linear(latent_dim, dim)
        self.pos_action = nn.Parameter(torch.zeros(1, max_actions, dim))
        self.pos_spatial = nn.Parameter(torch.zeros(1, 1, self.num_patches, dim))
        self.pos_frame = nn.Parameter(torch.zeros(1, max_actions + 1, 1, dim))
        # No QKV bias, as U-ViT (qkv_bias=False); it also spares each block an addmm bias pass.
        self.in_blocks = nn.ModuleList(Block(dim, heads, mlp_ratio, qkv_bias=False) for _ in range(depth // 2))
        self.mid_block = Block(dim, heads, mlp_ratio, qkv_bias=False)
        self.out_blocks = nn.ModuleList(
            Block(dim, heads, mlp_ratio, skip=True, qkv_bias=False) for _ in range(depth // 2)
        )
        self.norm = nn.LayerNorm(dim)
        self.decoder_pred = nn.Linear(dim, patch_dim)
        self.final_layer = nn.Conv2d(in_channels, in_channels, 3, padding=1) if final_conv else nn.Identity()
        # o_i and the noisy frames share pos_spatial: under "mimetic" (unit scale) a noisy patch finds
        # the o_i patch at its own place through the q = k attention, the copy path learned first.
        blocks = [*self.in_blocks, self.mid_block, *self.out_blocks]
        init_transformer(self, blocks, [self.pos_action, self.pos_spatial, self.pos_frame], self.pos_spatial, init)
        self.modulation = None
        if action_conditioning == "adaln":
            self.modulation = nn.ModuleList(nn.Linear(dim, 6 * dim) for _ in blocks)
            for lin in self.modulation:  # adaLN-Zero: starts as the unmodulated network
                nn.init.zeros_(lin.weight)
                nn.init.zeros_(lin.bias)
        if zero_init_output:
            nn.init.zeros_(self.decoder_pred.weight)
            nn.init.zeros_(self.decoder_pred.bias)
            if final_conv:
                nn.init.dirac_(self.final_layer.weight)
                nn.init.zeros_(self.final_layer.bias)
        self._masks: dict[tuple, Tensor | FrameBlockAttention] = {}

    @property
    def num_skips(self) -> int:
        return len(self.out_blocks)

    def mask(self, num_actions: int, with_cond: bool, device: torch.device) -> Tensor:
        """The dense (L, L) boolean mask, cached per (c, with_cond, device)."""
        key = ("dense", num_actions, with_cond, str(device))
        if key not in self._masks:
            self._masks[key] = structured_causal_mask(num_actions, self.num_patches, with_cond, device)
        return self._masks[key]

    def block_attention(self, num_actions: int, with_cond: bool, device: torch.device) -> FrameBlockAttention:
        key = ("structured", num_actions, with_cond, str(device))
        if key not in self._masks:
            self._masks[key] = FrameBlockAttention(num_actions, self.num_patches, with_cond, device)
        return self._masks[key]

    def _check(self, x_t: Tensor, t: Tensor, z: Tensor, cond: Tensor | None) -> None:
        if x_t.dim() != 5:
            raise ValueError(f"x_t must be (B, c, C, H, W), got {tuple(x_t.shape)}")
        b, c = x_t.shape[:2]
        frame = (self.in_channels, self.image_size, self.image_size)
        if tuple(x_t.shape[2:]) != frame:
            raise ValueError(f"world model frames must be {frame}, got {tuple(x_t.shape[2:])}; resize first")
        if not 1 <= c <= self.max_actions:
            raise ValueError(
                f"{c} target frames / action tokens but the world model allows 1..{self.max_actions} (max_actions)"
            )
        if tuple(z.shape) != (b, c, self.latent_dim):
            raise ValueError(f"z must be (B={b}, c={c}, latent_dim={self.latent_dim}), got {tuple(z.shape)}")
        if tuple(t.shape) != (b,):
            raise ValueError(f"t must have shape (B={b},), got {tuple(t.shape)}")
        if cond is not None and tuple(cond.shape) != (b, *frame):
            raise ValueError(f"cond must be (B={b}, {frame}), got {tuple(cond.shape)}")

    def _modulations(self, act_tok: Tensor, time_tok: Tensor, prefix: int, n: int) -> list:
        """Per block: None (token conditioning) or the six (B, L, D) adaLN tensors, zero on the
        prefix tokens and, on frame j's N tokens, a projection of SiLU(z_j embedding + time)."""
        blocks = 2 * len(self.in_blocks) + 1
        if self.modulation is None:
            return [None] * blocks
        b, c, d = act_tok.shape
        cond = nn.functional.silu(act_tok + time_tok)  # (B, c, D)
        out = []
        for lin in self.modulation:
            m = lin(cond).to(act_tok.dtype)  # (B, c, 6D)
            m = m[:, :, None].expand(b, c, n, 6 * d).reshape(b, c * n, 6 * d)
            m = torch.cat([m.new_zeros(b, prefix, 6 * d), m], dim=1)  # (B, L, 6D)
            out.append(m.chunk(6, dim=-1))
        return out

    def forward(self, x_t: Tensor, t: Tensor, z: Tensor, cond: Tensor | None) -> Tensor:
        """x_t (B, c, C, H, W), t (B,), z (B, c, latent_dim), cond (B, C, H, W) or None -> ε (B, c, C, H, W)."""
        self._check(x_t, t, z, cond)
        b, c = x_t.shape[:2]
        n = self.num_patches
        time_tok = self.time_embed(timestep_embedding(t, self.dim).to(x_t.dtype))[:, None]  # (B, 1, D)
        noisy = self.patch_embed(patchify(x_t, self.patch_size))  # (B, c, N, D)
        # Under autocast the projections return bf16 while the embeddings are fp32: cast the
        # embeddings, so the residual stream is one dtype and no block upcasts.
        dtype = noisy.dtype
        act_tok = self.action_embed(z.to(x_t.dtype)) + self.pos_action[:, :c].to(dtype)  # (B, c, D)
        noisy = (noisy + (self.pos_spatial + self.pos_frame[:, 1 : c + 1]).to(dtype)).flatten(
            1, 2
        )  # (B, cN, D)
        parts = [time_tok, act_tok]
        if cond is not None:
            cond_tok = self.patch_embed(patchify(cond, self.patch_size))
            parts.append(cond_tok + (self.pos_spatial[:, 0] + self.pos_frame[:, 0]).to(dtype))  # (B, N, D)
        parts.append(noisy)
        x = torch.cat([p.to(dtype) for p in parts], dim=1)  # (B, L, D)
        if self.attention == "dense":
            mask, attend = self.mask(c, cond is not None, x.device), None
        else:
            mask, attend = None, self.block_attention(c, cond is not None, x.device)
        mods = iter(self._modulations(act_tok, time_tok, x.shape[1] - c * n, n))
        skips = []
        for block in self.in_blocks:
            x = block(x, mask, attend=attend, mod=next(mods))
            skips.append(x)
        x = self.mid_block(x, mask, attend=attend, mod=next(mods))
        for block in self.out_blocks:
            x = block(x, mask, skips.pop(), attend=attend, mod=next(mods))
        x = self.decoder_pred(self.norm(x[:, -c * n :]))  # (B, cN, p*p*C)
        frames = unpatchify(
            x.view(b, c, n, -1), self.patch_size, self.in_channels, self.image_size, self.image_size
        )
        out = self.final_layer(frames.flatten(0, 1))  # conv mixes pixels within a frame only
        return out.view(b, c, self.in_channels, self.image_size, self.image_size)
