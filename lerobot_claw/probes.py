"""Probes that measure how much of a real quantity (the action, the next state) a set of features carries.

Pure torch, no LeRobot: `claw-diagnose` feeds them latents and frame differences, research scripts
can feed them anything `(N, D)`.

- `ridge_probe`: held-out R² per output dimension of a linear read-out fitted on a train split
  (`ridge_predict`: the same fit's predictions; `cross_validated_ridge`: one fit per fold, scored
  by `out_of_fold_r2`).
- `pca_fit` / `pca_apply`: principal components, for the pixel anchor (PCA of the raw frame
  difference to as many components as the latent has dimensions).
- `pixel_difference_features`: o_{i+s} - o_i flattened, the anchor's raw input.
- `nearest_neighbour_action_error` / `chance_action_error`: the paper's closest-action lookup
  (cosine nearest neighbour in a labelled set) scored as mean absolute error per action dimension,
  and the same error for always answering the lookup set's mean action.
- `episode_split`: the first three quarters of the episodes train, the last quarter tests, so a
  probe never scores on frames of an episode it was fitted on.
- `episode_folds` / `out_of_fold_r2`: k-fold cross-validation over whole episodes (each block of
  episodes held out in turn) and the R² of its held-out predictions, per fold and pooled: a probe
  scored on every episode once, with its spread over which episodes it is scored on.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from .planner import nearest_neighbour_actions


def _as_matrix(x: Tensor, name: str) -> Tensor:
    x = torch.as_tensor(x)
    if x.dim() == 1:
        x = x[:, None]
    if x.dim() != 2:
        raise ValueError(f"{name} must be (N, D) or (N,), got shape {tuple(x.shape)}")
    return x.to(torch.float64)


def r2_score(pred: Tensor, target: Tensor) -> Tensor:
    """1 - SS_res / SS_tot per column of `(N, D)` tensors; NaN for a column that is constant in `target`."""
    pred, target = _as_matrix(pred, "pred"), _as_matrix(target, "target")
    ss_res = (target - pred).pow(2).sum(dim=0)
    ss_tot = (target - target.mean(dim=0)).pow(2).sum(dim=0)
    r2 = 1.0 - ss_res / ss_tot.clamp_min(1e-300)
    return torch.where(ss_tot > 1e-12 * target.shape[0], r2, torch.full_like(r2, math.nan))


def ridge_probe(x_train: Tensor, y_train: Tensor, x_test: Tensor, y_test: Tensor, ridge: float = 1e-3) -> Tensor:
    """Held-out R² `(D_out,)` of a ridge regression from features to targets, per target dimension.

    The fit is `ridge_predict`'s. R² is scored on the test set against the test set's own mean: 0 = no
    better than that constant, 1 = perfect; NaN for a target dimension that is constant over the
    test set. Returns float32.
    """
    x_test, y_train, y_test = _as_matrix(x_test, "x_test"), _as_matrix(y_train, "y_train"), _as_matrix(y_test, "y_test")
    if x_test.shape[0] != y_test.shape[0]:
        raise ValueError(f"features and targets disagree in rows: test {x_test.shape[0]} vs {y_test.shape[0]}")
    if y_train.shape[1] != y_test.shape[1]:
        raise ValueError(f"train and test widths differ: y {tuple(y_train.shape)} / {tuple(y_test.shape)}")
    return r2_score(ridge_predict(x_train, y_train, x_test, ridge=ridge), y_test).float()


def ridge_predict(x_train: Tensor, y_train: Tensor, x_test: Tensor, ridge: float = 1e-3) -> Tensor:
    """Test predictions `(N_test, D_out)` (float64) of a ridge regression from features to targets.

    Features are standardised with the train set's mean and std; a feature whose train std is below
    1e-6 of the largest (constant up to rounding, e.g. a PCA coordinate beyond the train set's rank)
    carries no train information and is dropped, so it cannot blow up test predictions. A bias column
    is added (not penalised), and W = (XᵀX + ridge·N·I)⁻¹ XᵀY is solved in float64,
    i.e. `ridge` weighs the squared weights against the *mean* squared error.
    """
    x_train, x_test = _as_matrix(x_train, "x_train"), _as_matrix(x_test, "x_test")
    y_train = _as_matrix(y_train, "y_train")
    if x_train.shape[0] != y_train.shape[0]:
        raise ValueError(f"features and targets disagree in rows: train {x_train.shape[0]} vs {y_train.shape[0]}")
    if x_train.shape[1] != x_test.shape[1]:
        raise ValueError(f"train and test widths differ: x {tuple(x_train.shape)} / {tuple(x_test.shape)}")
    if x_train.shape[0] < 2 or x_test.shape[0] < 1:
        raise ValueError(f"ridge_probe needs >= 2 train rows and >= 1 test row, got {x_train.shape[0]} and {x_test.shape[0]}")
    mean = x_train.mean(dim=0)
    std = x_train.std(dim=0)
    keep = std > 1e-6 * std.max().clamp_min(1e-300)
    scale = torch.where(keep, 1.0 / std.clamp_min(1e-300), torch.zeros_like(std))
    n = x_train.shape[0]

    def design(x: Tensor) -> Tensor:
        return torch.cat([(x - mean) * scale, torch.ones(x.shape[0], 1, dtype=x.dtype)], dim=1)

    a = design(x_train)
    penalty = torch.full((a.shape[1],), ridge * n, dtype=a.dtype)
    penalty[-1] = 0.0  # the bias is free
    w = torch.linalg.solve(a.T @ a + torch.diag(penalty), a.T @ y_train)
    return design(x_test) @ w


def out_of_fold_r2(predictions: list[Tensor], targets: list[Tensor]) -> tuple[Tensor, Tensor]:
    """R² of cross-validated predictions: `(per_fold (k, D), pooled (D,))`, float32.

    `predictions[j]` / `targets[j]`: fold j's held-out predictions and true targets `(N_j, D)`. Every
    fold is scored against the target's variance over *all* folds' rows (per dimension), not its
    own: a fold whose episodes barely move one dimension then does not blow its R² up, and the
    folds' row-weighted mean is exactly the pooled out-of-fold R² (1 − Σ SS_res / SS_tot over every
    row). NaN for a dimension constant over all rows.
    """
    if not predictions or len(predictions) != len(targets):
        raise ValueError(f"out_of_fold_r2 needs one prediction per fold's targets, got {len(predictions)} / {len(targets)}")
    preds = [_as_matrix(p, "prediction") for p in predictions]
    trues = [_as_matrix(t, "target") for t in targets]
    if any(p.shape != t.shape for p, t in zip(preds, trues, strict=True)):
        raise ValueError(f"prediction and target shapes differ: {[(tuple(p.shape), tuple(t.shape)) for p, t in zip(preds, trues)]}")
    y = torch.cat(trues)
    var = (y - y.mean(dim=0)).pow(2).mean(dim=0)
    constant = var <= 1e-12
    var = var.clamp_min(1e-300)
    per_fold = torch.stack([1.0 - (t - p).pow(2).mean(dim=0) / var for p, t in zip(preds, trues, strict=True)])
    pooled = 1.0 - torch.cat([(t - p).pow(2) for p, t in zip(preds, trues, strict=True)]).mean(dim=0) / var
    nan = torch.full_like(pooled, math.nan)
    return torch.where(constant, nan, per_fold).float(), torch.where(constant, nan, pooled).float()


def cross_validated_ridge(
    features: Tensor | list[Tensor], target: Tensor, folds: list[Tensor], ridge: float = 1e-3
) -> tuple[Tensor, Tensor]:
    """`out_of_fold_r2` of one ridge fit per fold: fold j fits on the rows outside `folds[j]` (a
    boolean test mask, e.g. from `episode_folds`) and predicts the rows inside it. `features`: one
    `(N, D_in)` tensor for every fold, or a list with fold j's own features (a PCA refitted per fold)."""
    per_fold = features if isinstance(features, list) else [features] * len(folds)
    target = _as_matrix(target, "target")
    preds = [ridge_predict(f[~test], target[~test], f[test], ridge=ridge) for f, test in zip(per_fold, folds, strict=True)]
    return out_of_fold_r2(preds, [target[test] for test in folds])


def pca_fit(x: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """Mean `(D,)` and the top-`k` principal directions `(k, D)` (orthonormal rows) of `x` `(N, D)`.

    `k` is capped at min(N - 1, D), the rank of the centred data (at least 1). Exact
    (eigendecomposition of the D×D covariance in float64) up to
    D = 4096; wider inputs use torch's randomised low-rank SVD with a fixed seed. Returns float32.
    """
    x = _as_matrix(x, "x")
    if k < 1:
        raise ValueError(f"pca_fit needs k >= 1, got {k}")
    k = max(1, min(k, x.shape[0] - 1, x.shape[1]))
    mean = x.mean(dim=0)
    centred = x - mean
    if x.shape[1] <= 4096:
        _, vectors = torch.linalg.eigh(centred.T @ centred)  # ascending eigenvalues
        components = vectors[:, -k:].flip(1).T
    else:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            _, _, v = torch.svd_lowrank(centred, q=min(k + 10, *x.shape), niter=4)
        components = v[:, :k].T
    return mean.float(), components.contiguous().float()


def pca_apply(x: Tensor, mean: Tensor, components: Tensor) -> Tensor:
    """Coordinates `(N, k)` of `x` `(N, D)` on the components from `pca_fit`."""
    x = _as_matrix(x, "x").float()
    return (x - mean.float()) @ components.float().T


def pixel_difference_features(prev: Tensor, next: Tensor) -> Tensor:  # noqa: A002  (the frame o_{i+s})
    """o_{i+s} - o_i flattened: `(N, C, H, W)` pairs → `(N, C·H·W)` float32."""
    if prev.shape != next.shape:
        raise ValueError(f"prev and next frames differ in shape: {tuple(prev.shape)} vs {tuple(next.shape)}")
    return (next.float() - prev.float()).flatten(1)


def nearest_neighbour_action_error(z_query: Tensor, z_lookup: Tensor, a_query: Tensor, a_lookup: Tensor) -> Tensor:
    """Per-dimension mean |a_lookup[nn] - a_query| `(A,)`, nn = the lookup latent of highest cosine
    similarity to each query latent (the paper's closest-action lookup; ties take the first)."""
    if z_query.shape[0] != a_query.shape[0]:
        raise ValueError(f"{z_query.shape[0]} query latents but {a_query.shape[0]} query actions")
    a_query, a_lookup = _as_matrix(a_query, "a_query"), _as_matrix(a_lookup, "a_lookup")
    retrieved = nearest_neighbour_actions(z_query, z_lookup, a_lookup)
    return (retrieved - a_query).abs().mean(dim=0).float()


def chance_action_error(a_query: Tensor, a_lookup: Tensor) -> Tensor:
    """The chance baseline of `nearest_neighbour_action_error`: always answer the lookup set's mean action."""
    a_query, a_lookup = _as_matrix(a_query, "a_query"), _as_matrix(a_lookup, "a_lookup")
    return (a_lookup.mean(dim=0) - a_query).abs().mean(dim=0).float()


def episode_split(episode_index: Tensor, frac: float = 0.75) -> Tensor:
    """Boolean train mask over rows: rows of the first ⌊frac·E⌋ episodes (sorted unique ids; at least
    one, and at least one episode left for testing) are True, the rest False."""
    ids = torch.as_tensor(episode_index).reshape(-1)
    unique = torch.unique(ids)  # sorted
    if unique.numel() < 2:
        raise ValueError(
            f"episode_split needs at least 2 episodes to hold one out, got {unique.numel()}; record or select more episodes"
        )
    if not 0.0 < frac < 1.0:
        raise ValueError(f"episode_split frac must be in (0, 1), got {frac}")
    n_train = min(max(int(math.floor(frac * unique.numel())), 1), unique.numel() - 1)
    return torch.isin(ids, unique[:n_train])


def episode_folds(episode_index: Tensor, k: int = 4) -> list[Tensor]:
    """Boolean *test* masks over rows of k-fold cross-validation over whole episodes.

    The sorted unique episode ids are cut into min(k, E) contiguous blocks whose sizes differ by at
    most one (larger blocks first); fold j tests on block j and trains on the rest, so every row is
    tested exactly once and never beside its own episode. When k divides E the last fold's test set is
    `~episode_split(episode_index, frac=1 - 1/k)`: with k = 4 the last fold is the standard split."""
    ids = torch.as_tensor(episode_index).reshape(-1)
    unique = torch.unique(ids)  # sorted
    if unique.numel() < 2:
        raise ValueError(
            f"episode_folds needs at least 2 episodes to hold one out, got {unique.numel()}; record or select more episodes"
        )
    if k < 2:
        raise ValueError(f"episode_folds needs k >= 2 folds, got {k}")
    return [torch.isin(ids, block) for block in torch.tensor_split(unique, min(k, unique.numel()))]
