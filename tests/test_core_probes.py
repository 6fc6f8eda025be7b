"""lerobot_claw.probes on synthetic data with known answers: ridge R², PCA, NN lookup, episode split."""

from __future__ import annotations

import math

import pytest
import torch

from lerobot_claw import (
    chance_action_error,
    cross_validated_ridge,
    episode_folds,
    episode_split,
    nearest_neighbour_action_error,
    out_of_fold_r2,
    pca_apply,
    pca_fit,
    pixel_difference_features,
    r2_score,
    ridge_predict,
    ridge_probe,
)


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def test_latents_that_are_a_linear_map_of_the_action_give_r2_near_one():
    g = _gen(0)
    actions = torch.randn(600, 4, generator=g)
    mix = torch.randn(4, 32, generator=g)
    latents = actions @ mix + 3.0 + 1e-3 * torch.randn(600, 32, generator=g)  # offset: the bias term matters
    r2 = ridge_probe(latents[:450], actions[:450], latents[450:], actions[450:])
    assert r2.shape == (4,) and r2.dtype == torch.float32
    assert (r2 > 0.99).all(), r2


def test_noise_latents_give_r2_near_zero():
    g = _gen(1)
    actions = torch.randn(6000, 3, generator=g)
    latents = torch.randn(6000, 32, generator=g)
    r2 = ridge_probe(latents[:4000], actions[:4000], latents[4000:], actions[4000:])
    # Overfitting 32 weights on 4,000 rows costs about 32/4000 of R²; noise can never explain the test set.
    assert (r2 <= 0.1).all() and (r2 >= -0.1).all(), r2


def test_ridge_probe_reads_one_informative_feature_among_noise():
    g = _gen(2)
    y = torch.randn(500, 1, generator=g)
    x = torch.cat([torch.randn(500, 8, generator=g), 2.0 * y + 0.5 * torch.randn(500, 1, generator=g)], dim=1)
    r2 = float(ridge_probe(x[:400], y[:400], x[400:], y[400:])[0])
    # y = (x - 0.5 n) / 2: the best linear read-out leaves 1 - 4/(4 + 0.25) of the variance explained.
    assert r2 == pytest.approx(4.0 / 4.25, abs=0.05)


def test_r2_is_nan_for_a_constant_test_target_and_exact_for_a_perfect_fit():
    target = torch.tensor([[1.0, 2.0], [1.0, 3.0], [1.0, 4.0]])
    r2 = r2_score(target.clone(), target)
    assert math.isnan(float(r2[0])) and float(r2[1]) == pytest.approx(1.0)
    assert float(r2_score(torch.full((3, 1), 3.0), target[:, 1:])[0]) == pytest.approx(0.0)


def test_a_feature_constant_on_the_train_set_cannot_blow_up_the_test_prediction():
    """E.g. a PCA coordinate beyond the train set's rank: ~1e-9 on train, O(1) on test."""
    g = _gen(7)
    y = torch.randn(300, 2, generator=g)
    x = torch.cat([y @ torch.randn(2, 6, generator=g), torch.zeros(300, 1)], dim=1)
    x[:200, -1] = 1e-9 * torch.randn(200, generator=g)
    x[200:, -1] = torch.randn(100, generator=g)
    r2 = ridge_probe(x[:200], y[:200], x[200:], y[200:])
    assert (r2 > 0.99).all(), r2


def test_ridge_probe_rejects_mismatched_rows():
    with pytest.raises(ValueError, match="disagree in rows"):
        ridge_probe(torch.zeros(5, 2), torch.zeros(4, 1), torch.zeros(3, 2), torch.zeros(3, 1))


def test_pca_recovers_a_planted_low_rank_subspace():
    g = _gen(3)
    basis, _ = torch.linalg.qr(torch.randn(50, 3, generator=g))  # (50, 3) orthonormal columns
    coords = torch.randn(400, 3, generator=g) * torch.tensor([5.0, 3.0, 2.0])
    x = coords @ basis.T + 7.0 + 0.01 * torch.randn(400, 50, generator=g)
    mean, components = pca_fit(x, 3)
    assert components.shape == (3, 50)
    assert torch.allclose(components @ components.T, torch.eye(3), atol=1e-5)
    # Same subspace: projecting the planted basis onto the components loses nothing.
    assert torch.allclose((components @ basis).pow(2).sum(dim=0), torch.ones(3), atol=1e-3)
    assert torch.allclose(mean, torch.full((50,), 7.0), atol=0.5)
    projected = pca_apply(x, mean, components)
    assert projected.shape == (400, 3)
    # Components come in order of variance: the first coordinate spreads most.
    assert projected.std(dim=0)[0] > projected.std(dim=0)[1] > projected.std(dim=0)[2]


def test_pca_caps_k_and_handles_wide_inputs():
    g = _gen(4)
    x = torch.randn(20, 5000, generator=g)  # wider than the exact path: randomised SVD
    mean, components = pca_fit(x, 50)
    assert components.shape == (19, 5000)  # k capped at the centred rank min(N - 1, D)
    assert pca_apply(x, mean, components).shape == (20, 19)
    basis, _ = torch.linalg.qr(torch.randn(5000, 2, generator=g))
    wide = torch.randn(60, 2, generator=g) * torch.tensor([4.0, 2.0]) @ basis.T
    _, comps = pca_fit(wide, 2)
    assert torch.allclose((comps @ basis).pow(2).sum(dim=0), torch.ones(2), atol=1e-3)


def test_pixel_difference_features_flatten_next_minus_prev():
    prev = torch.zeros(2, 3, 4, 4, dtype=torch.uint8)
    nxt = prev.clone()
    nxt[1, 2, 3, 3] = 5
    feats = pixel_difference_features(prev, nxt)
    assert feats.shape == (2, 48) and feats.dtype == torch.float32
    assert feats[0].abs().sum() == 0 and feats[1, -1] == 5.0 and feats[1, :-1].abs().sum() == 0
    with pytest.raises(ValueError, match="differ in shape"):
        pixel_difference_features(prev, nxt[:1])


def test_nearest_neighbour_lookup_returns_exact_actions_for_identical_latents():
    g = _gen(5)
    z = torch.nn.functional.normalize(torch.randn(64, 16, generator=g), dim=-1)
    actions = torch.randn(64, 4, generator=g)
    assert torch.equal(nearest_neighbour_action_error(z, z, actions, actions), torch.zeros(4))
    # Cosine, not Euclidean: a rescaled query finds the same neighbour.
    assert torch.equal(nearest_neighbour_action_error(3.0 * z[:8], z, actions[:8], actions), torch.zeros(4))
    chance = chance_action_error(actions, actions)
    assert chance.shape == (4,) and (chance > 0.3).all()
    expected = (actions - actions.mean(dim=0)).abs().mean(dim=0)
    assert torch.allclose(chance, expected)


def test_nearest_neighbour_error_of_unrelated_latents_is_near_chance():
    g = _gen(6)
    actions = torch.randn(2000, 2, generator=g)
    z = torch.randn(2000, 16, generator=g)
    nn_err = nearest_neighbour_action_error(z[1000:], z[:1000], actions[1000:], actions[:1000])
    chance = chance_action_error(actions[1000:], actions[:1000])
    # A random neighbour's action is an independent draw: E|a - a'| = sqrt(2) E|a - mean|.
    assert torch.allclose(nn_err / chance, torch.full((2,), math.sqrt(2.0)), atol=0.15)


def test_episode_split_keeps_episodes_whole_and_trains_on_the_first_three_quarters():
    episodes = torch.tensor([7, 7, 3, 3, 3, 9, 1, 1, 5, 5, 5, 5, 9, 2, 4, 8])  # 8 episodes, shuffled rows
    train = episode_split(episodes)
    assert train.dtype == torch.bool and train.shape == episodes.shape
    train_ids, test_ids = set(episodes[train].tolist()), set(episodes[~train].tolist())
    assert train_ids.isdisjoint(test_ids)
    assert train_ids == {1, 2, 3, 4, 5, 7} and test_ids == {8, 9}
    assert set(episodes[episode_split(episodes, frac=0.5)].tolist()) == {1, 2, 3, 4}
    # Two episodes: one each side; one episode cannot be split.
    assert episode_split(torch.tensor([4, 4, 6])).tolist() == [True, True, False]
    with pytest.raises(ValueError, match="at least 2 episodes"):
        episode_split(torch.tensor([0, 0, 0]))


def test_episode_folds_test_every_row_once_in_whole_episodes():
    episodes = torch.tensor([7, 7, 3, 3, 3, 9, 1, 1, 5, 5, 5, 5, 9, 2, 4, 8, 6, 0])  # 10 episodes, shuffled
    folds = episode_folds(episodes, k=4)
    assert len(folds) == 4 and all(f.dtype == torch.bool and f.shape == episodes.shape for f in folds)
    assert torch.stack(folds).sum(dim=0).tolist() == [1] * len(episodes)  # every row tested exactly once
    # Contiguous blocks of the sorted ids, the larger first: 3 / 3 / 2 / 2 episodes.
    assert [sorted(set(episodes[f].tolist())) for f in folds] == [[0, 1, 2], [3, 4, 5], [6, 7], [8, 9]]
    # k divides E: the last fold is the standard split's test set.
    eight = torch.tensor([7, 7, 3, 3, 3, 9, 1, 1, 5, 5, 5, 5, 9, 2, 4, 8])
    assert torch.equal(episode_folds(eight, k=4)[-1], ~episode_split(eight))
    # More folds than episodes: one fold per episode.
    assert [sorted(set(eight[f].tolist())) for f in episode_folds(eight, k=20)] == [[i] for i in (1, 2, 3, 4, 5, 7, 8, 9)]
    with pytest.raises(ValueError, match="at least 2 episodes"):
        episode_folds(torch.tensor([0, 0]))
    with pytest.raises(ValueError, match="k >= 2"):
        episode_folds(episodes, k=1)


def test_cross_validated_ridge_r2_reads_a_linear_map_and_not_noise():
    """The folds' known answers, as the action probe uses them: a linear map of the action gives R² ≈ 1
    in every fold and pooled, noise ≈ 0."""
    g = _gen(3)
    episodes = torch.arange(16).repeat_interleave(100)
    actions = torch.randn(1600, 3, generator=g)
    mapped = actions @ torch.randn(3, 32, generator=g) + 2.0 + 1e-3 * torch.randn(1600, 32, generator=g)
    noise = torch.randn(1600, 32, generator=g)
    folds = episode_folds(episodes, k=4)
    for latents, low, high in ((mapped, 0.99, 1.0), (noise, -0.1, 0.1)):
        preds = [ridge_predict(latents[~t], actions[~t], latents[t]) for t in folds]
        per_fold, pooled = out_of_fold_r2(preds, [actions[t] for t in folds])
        assert per_fold.shape == (4, 3) and pooled.shape == (3,)
        # cross_validated_ridge is that loop (one features tensor, or one per fold).
        for features in (latents, [latents] * len(folds)):
            assert all(torch.equal(a, b) for a, b in zip(cross_validated_ridge(features, actions, folds), (per_fold, pooled)))
        assert ((per_fold >= low) & (per_fold <= high)).all() and ((pooled >= low) & (pooled <= high)).all(), per_fold
        # ridge_probe is the same fit scored on one fold against that fold's own mean.
        r2 = ridge_probe(latents[~folds[0]], actions[~folds[0]], latents[folds[0]], actions[folds[0]])
        assert torch.allclose(r2, r2_score(preds[0], actions[folds[0]]).float())


def test_out_of_fold_r2_scores_every_fold_against_the_whole_variance():
    g = _gen(4)
    y = [torch.randn(50, 2, generator=g), torch.randn(30, 2, generator=g)]
    y[1][:, 1] = 0.5  # fold 1 barely moves dim 1: its own-variance R² would be -inf
    pred = [t + 0.1 * torch.randn(t.shape, generator=g) for t in y]
    per_fold, pooled = out_of_fold_r2(pred, y)
    assert torch.isfinite(per_fold).all() and (per_fold > 0.9).all(), per_fold
    # The folds' row-weighted mean is the pooled R².
    assert torch.allclose((per_fold * torch.tensor([[50.0], [30.0]]) / 80).sum(dim=0), pooled, atol=1e-6)
    # Predicting the pooled mean everywhere scores 0; a constant dimension over all rows is NaN.
    everything = torch.cat(y)
    mean_pred = [everything.mean(dim=0).expand_as(t) for t in y]
    assert torch.allclose(out_of_fold_r2(mean_pred, y)[1], torch.zeros(2), atol=1e-6)
    flat = [torch.ones(5, 1), torch.ones(4, 1)]
    assert torch.isnan(out_of_fold_r2(flat, flat)[1]).all()
    with pytest.raises(ValueError, match="shapes differ"):
        out_of_fold_r2([torch.zeros(3, 2)], [torch.zeros(3, 1)])
