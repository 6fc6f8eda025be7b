"""Views 1–4: a dataset episode with its latents, imagination, action transfer, latent retrieval.

Every view logs under its own root entity with its own timeline, so several views can share one
recording; each returns the blueprint container that lays it out.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch

from claw_pipeline.common.views import (
    LATENT_KEY,
    ORIGINAL_ACTION_KEY,
    DatasetView,
    claw_image_size,
    claw_stride,
    psnr_uint8,
    relabel_info,
    resize_frames,
    to_uint8_hwc,
)


def _latent_names(rec: rr.RecordingStream, entity: str, dim: int, prefix: str = "z") -> None:
    rec.log(entity, rr.SeriesLines(names=[f"{prefix}{i}" for i in range(dim)]), static=True)


def dataset_latents(data: DatasetView, ep: int | None = None) -> np.ndarray | None:
    """The latent-action column of a relabelled dataset, or None when the dataset has none."""
    info = relabel_info(data.root)
    key = info.get("latent_key", LATENT_KEY) if info else LATENT_KEY
    if not data.has(key):
        return None
    z = data.column(key, ep)
    if info is None:
        # Not written by claw-relabel: accept the column only if it looks like latents (unit norm,
        # architecture.md) — a robot dataset's `action` is not one.
        if z.ndim != 2 or not np.allclose(np.linalg.norm(z, axis=-1), 1.0, atol=1e-3):
            return None
    return z


def model_latents(policy, frames: torch.Tensor, device: str) -> torch.Tensor:
    """(T, 3, H, W) [0, 1] frames already `stride` apart → (T-1, latent_dim) latents."""
    with torch.no_grad():
        return policy.encode_latent_actions(frames[None].to(device))[0].float().cpu()


def _rollout(policy, first: torch.Tensor, z: torch.Tensor, device: str, num_steps: int | None, seed: int):
    gen = torch.Generator(device=device).manual_seed(seed)
    size = claw_image_size(policy)
    first = resize_frames(first[None], size).to(device)
    with torch.no_grad():
        out = policy.rollout(first, z[None].to(device), num_steps=num_steps, generator=gen)
    return out[0].float().cpu()  # (L, 3, size, size)


def log_episode(rec, data: DatasetView, ep: int, policy=None, device: str = "cpu", root: str = "episode"):
    """View 1: frames on `frame_index`/`timestamp`, latents (+ original actions) as time series."""
    data.check_episode(ep, "--episode")
    frames = data.episode_frames(ep)
    z = dataset_latents(data, ep)
    source = "dataset column `action`"
    if z is None and policy is not None:
        stride = claw_stride(policy)
        z_model = model_latents(policy, frames, device) if stride == 1 else None
        if z_model is None:  # pairs (o_t, o_{t+stride}) for every t that has a partner
            pairs = torch.stack([frames[:-stride], frames[stride:]], dim=1)
            with torch.no_grad():
                z_model = torch.cat([policy.encode_latent_actions(p[None].to(device))[0].cpu() for p in pairs])
        z = z_model.numpy()
        source = f"computed with the claw checkpoint (stride {stride})"
    orig_key = (relabel_info(data.root) or {}).get("original_action_key") or ORIGINAL_ACTION_KEY
    original = data.column(orig_key, ep) if data.has(orig_key) else None
    if original is None and z is None and data.has(LATENT_KEY):
        original = data.column(LATENT_KEY, ep)  # a robot dataset: its real actions
    rec.log(f"{root}/info", rr.TextDocument(
        f"episode {ep} of {data.repo_id} ({len(frames)} frames, {data.fps} fps)\n"
        f"task: {data.task(ep)}\nlatents: {source if z is not None else 'none'}"), static=True)
    if z is not None:
        _latent_names(rec, f"{root}/latent", z.shape[-1])
    if original is not None:
        _latent_names(rec, f"{root}/original_action", original.shape[-1], prefix="a")
    images = to_uint8_hwc(frames)
    for t, img in enumerate(images):
        rec.set_time("frame_index", sequence=t)
        rec.set_time("timestamp", duration=t / data.fps)
        rec.log(f"{root}/camera", rr.Image(img))
        if z is not None and t < len(z):
            rec.log(f"{root}/latent", rr.Scalars(z[t]))
            rec.log(f"{root}/latent_norm", rr.Scalars(float(np.linalg.norm(z[t]))))
        if original is not None and t < len(original):
            rec.log(f"{root}/original_action", rr.Scalars(original[t]))
    plots = [rrb.TimeSeriesView(origin=f"/{root}/latent", name="latent action z_t")] if z is not None else []
    if original is not None:
        plots.append(rrb.TimeSeriesView(origin=f"/{root}/original_action", name="original action"))
    return rrb.Horizontal(
        rrb.Vertical(rrb.Spatial2DView(origin=f"/{root}/camera", name="camera"),
                     rrb.TextDocumentView(origin=f"/{root}/info", name="info"), row_shares=[3, 1]),
        rrb.Vertical(*plots) if plots else rrb.TextDocumentView(origin=f"/{root}/info"),
        name="1 episode",
    )


def log_imagination(rec, data: DatasetView, policy, ep: int, start: int, horizon: int, device: str = "cpu",
                    num_steps: int | None = None, seed: int = 0, root: str = "imagination") -> dict:
    """View 2: ground truth vs the world model's rollout from the first frame with the inferred latents.

    Returns the logged per-step PSNR (dB, on the displayed 8-bit frames) for the caller's summary.
    """
    data.check_episode(ep, "--episode")
    stride, size = claw_stride(policy), claw_image_size(policy)
    frames = data.episode_frames(ep, start, start + horizon * stride + 1, stride)
    if len(frames) < 2:
        raise ValueError(f"episode {ep} has no transition from --start_frame={start} with stride {stride}")
    z = model_latents(policy, frames, device)
    pred = _rollout(policy, frames[0], z, device, num_steps, seed)
    gt = to_uint8_hwc(resize_frames(frames, size))
    pr = to_uint8_hwc(pred)
    _latent_names(rec, f"{root}/latent", z.shape[-1])
    rec.log(f"{root}/info", rr.TextDocument(
        f"episode {ep}, frames {start}..{start + (len(frames) - 1) * stride} every {stride}; rollout from the first "
        f"frame with the latents inferred from the ground truth; PSNR on 8-bit frames at {size}x{size}"), static=True)
    psnrs = []
    for k in range(len(frames)):
        rec.set_time("step", sequence=k)
        rec.log(f"{root}/ground_truth", rr.Image(gt[k]))
        rec.log(f"{root}/rollout", rr.Image(gt[0] if k == 0 else pr[k - 1]))
        if k > 0:
            value = psnr_uint8(pr[k - 1], gt[k])
            psnrs.append(value)
            rec.log(f"{root}/psnr", rr.Scalars(value))
            rec.log(f"{root}/latent", rr.Scalars(z[k - 1].numpy()))
    view = rrb.Vertical(
        rrb.Horizontal(rrb.Spatial2DView(origin=f"/{root}/ground_truth", name="ground truth"),
                       rrb.Spatial2DView(origin=f"/{root}/rollout", name="rollout")),
        rrb.Horizontal(rrb.TimeSeriesView(origin=f"/{root}/psnr", name="PSNR (dB)"),
                       rrb.TimeSeriesView(origin=f"/{root}/latent", name="inferred latents")),
        name="2 imagination",
    )
    return {"view": view, "psnr": psnrs}


def log_transfer(rec, data: DatasetView, policy, source_ep: int, target_ep: int, start: int, horizon: int,
                 device: str = "cpu", num_steps: int | None = None, seed: int = 0, root: str = "transfer"):
    """View 3 (paper Fig. 3): the source episode's latents applied to the target episode's first frame."""
    data.check_episode(source_ep, "--episode")
    data.check_episode(target_ep, "--target_episode")
    stride, size = claw_stride(policy), claw_image_size(policy)
    src = data.episode_frames(source_ep, start, start + horizon * stride + 1, stride)
    tgt = data.episode_frames(target_ep, start, start + horizon * stride + 1, stride)
    z = model_latents(policy, src, device)
    pred = to_uint8_hwc(_rollout(policy, tgt[0], z, device, num_steps, seed))
    src_u8, tgt_u8 = to_uint8_hwc(resize_frames(src, size)), to_uint8_hwc(resize_frames(tgt, size))
    rec.log(f"{root}/info", rr.TextDocument(
        f"latents of episode {source_ep} ({data.task(source_ep)}) applied to the first frame of episode "
        f"{target_ep} ({data.task(target_ep)}); stride {stride}"), static=True)
    _latent_names(rec, f"{root}/latent", z.shape[-1])
    for k in range(len(src)):
        rec.set_time("step", sequence=k)
        rec.log(f"{root}/source", rr.Image(src_u8[k]))
        if k < len(tgt_u8):
            rec.log(f"{root}/target", rr.Image(tgt_u8[k]))
        rec.log(f"{root}/transferred", rr.Image(tgt_u8[0] if k == 0 else pred[k - 1]))
        if k > 0:
            rec.log(f"{root}/latent", rr.Scalars(z[k - 1].numpy()))
    return rrb.Vertical(
        rrb.Horizontal(rrb.Spatial2DView(origin=f"/{root}/source", name="source episode"),
                       rrb.Spatial2DView(origin=f"/{root}/transferred", name="source latents on target frame"),
                       rrb.Spatial2DView(origin=f"/{root}/target", name="target episode (real)")),
        rrb.TimeSeriesView(origin=f"/{root}/latent", name="source latents"),
        name="3 transfer",
    )


def retrieval_database(data: DatasetView, policy, stride: int, device: str, max_frames: int):
    """(latents (N, D), before indices (N,), after indices (N,), episode of each (N,)) over the dataset."""
    zs, before, after, episode = [], [], [], []
    z_all = dataset_latents(data)
    budget = max_frames
    for ep, (first, last) in enumerate(data.ranges):
        idx = np.arange(first, last - stride)
        if len(idx) == 0 or budget <= 0:
            continue
        idx = idx[:budget]
        budget -= len(idx)
        if z_all is not None:
            z = z_all[idx]
        elif policy is not None:
            frames = data.episode_frames(ep)
            local = idx - first
            pairs = torch.stack([frames[local], frames[local + stride]], dim=1)  # (n, 2, 3, H, W)
            with torch.no_grad():
                z = policy.encode_latent_actions(pairs.to(device))[:, 0].float().cpu().numpy()
        else:
            raise ValueError(f"{data.root} has no latent `action` column; pass --claw_path to compute latents")
        zs.append(z)
        before.append(idx)
        after.append(idx + stride)
        episode.append(np.full(len(idx), ep))
    if not zs:
        raise ValueError(f"{data.root} has no transition of stride {stride} for retrieval")
    return np.concatenate(zs).astype(np.float32), np.concatenate(before), np.concatenate(after), np.concatenate(episode)


def nearest(z: np.ndarray, query: int, k: int, exclude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices and ℓ2 distances of the k nearest rows of `z` to row `query`, rows in `exclude` left out."""
    d = np.linalg.norm(z - z[query], axis=1)
    d[exclude] = np.inf
    order = np.argsort(d, kind="stable")[:k]
    order = order[np.isfinite(d[order])]
    return order, d[order]


def log_retrieval(rec, data: DatasetView, policy, stride: int, queries: list[tuple[int, int]], top_k: int,
                  device: str = "cpu", max_frames: int = 5000, exclude_same_episode: bool = True,
                  root: str = "retrieval") -> dict:
    """View 4 (paper Fig. 2): query transitions and their top-k ℓ2 neighbours in latent space."""
    z, before, after, episode = retrieval_database(data, policy, stride, device, max_frames)
    results = []
    for q, (ep, frame) in enumerate(queries):
        data.check_episode(ep, "--episode")
        hits = np.nonzero((episode == ep) & (before == data.ranges[ep][0] + frame))[0]
        if len(hits) == 0:
            raise ValueError(f"query (episode {ep}, frame {frame}) has no stride-{stride} transition in the database")
        qi = int(hits[0])
        exclude = np.nonzero(episode == ep)[0] if exclude_same_episode else np.array([qi])
        nn_idx, nn_dist = nearest(z, qi, top_k, exclude)
        rec.set_time("query", sequence=q)
        rec.log(f"{root}/query/before", rr.Image(to_uint8_hwc(data.frame(before[qi]))))
        rec.log(f"{root}/query/after", rr.Image(to_uint8_hwc(data.frame(after[qi]))))
        lines = [f"query {q}: episode {ep}, frame {frame} → {frame + stride}"]
        for rank, (j, dist) in enumerate(zip(nn_idx, nn_dist, strict=True)):
            rec.log(f"{root}/neighbour_{rank}/before", rr.Image(to_uint8_hwc(data.frame(before[j]))))
            rec.log(f"{root}/neighbour_{rank}/after", rr.Image(to_uint8_hwc(data.frame(after[j]))))
            rec.log(f"{root}/neighbour_{rank}/distance", rr.Scalars(float(dist)))
            ep_j = int(episode[j])
            lines.append(f"#{rank}: episode {ep_j}, frame {int(before[j]) - data.ranges[ep_j][0]}, ℓ2 {dist:.4f}")
        rec.log(f"{root}/info", rr.TextDocument("\n".join(lines)))
        results.append({"query": (ep, frame), "neighbours": [int(j) for j in nn_idx],
                        "distances": [float(d) for d in nn_dist]})
    cols = [rrb.Vertical(rrb.Spatial2DView(origin=f"/{root}/query/before", name="query o_t"),
                         rrb.Spatial2DView(origin=f"/{root}/query/after", name="query o_t+s"))]
    for rank in range(top_k):
        cols.append(rrb.Vertical(rrb.Spatial2DView(origin=f"/{root}/neighbour_{rank}/before", name=f"#{rank} o_t"),
                                 rrb.Spatial2DView(origin=f"/{root}/neighbour_{rank}/after", name=f"#{rank} o_t+s")))
    view = rrb.Vertical(rrb.Horizontal(*cols), rrb.TextDocumentView(origin=f"/{root}/info", name="neighbours"),
                        row_shares=[3, 1], name="4 retrieval")
    return {"view": view, "results": results}
