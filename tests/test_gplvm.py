"""The GPLVM latent space: decoder, PCA start, objective, state."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from ordirl_batch import GPLVM
from ordirl_batch.errors import InputDataError, ModelError
from ordirl_batch.model.gplvm import pca, pca_reconstruction_rmse
from ordirl_batch.model.kernel import matern32


def _weights(N=18, D=24, seed=0):
    """Weights on a curved 2-D manifold in D dimensions (not linear: PCA-2 cannot rebuild it)."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(-1, 1, size=(N, 2))
    feats = np.c_[t, np.sin(3 * t), t[:, :1] * t[:, 1:]]
    return feats @ rng.normal(size=(feats.shape[1], D)) * 2.0 + 4.0


@pytest.fixture(scope="module")
def fitted():
    W = _weights()
    return GPLVM(2, max_iter=150).fit(W), W


def test_decoder_reproduces_training_weights_better_than_pca(fitted):
    g, W = fitted
    mean, var = g.decode(g.Z)
    assert mean.shape == W.shape and var.shape == W.shape
    rmse = g.reconstruction_rmse(W)
    assert rmse < 0.02 * W.std()
    assert rmse < 0.1 * pca_reconstruction_rmse(W, 2)
    np.testing.assert_allclose(mean, W, atol=0.05 * W.std())


def test_decoder_variance_grows_away_from_the_data(fitted):
    g, W = fitted
    _, var_at = g.decode(g.Z[:3])
    _, var_far = g.decode(g.Z[:3] + 50.0)
    assert np.all(var_at >= 0) and np.all(var_far > 10 * var_at.max())
    # Far away the decoder falls back to the weights' mean, with the prior variance.
    mean_far, _ = g.decode(np.array([[80.0, -80.0]]))
    np.testing.assert_allclose(mean_far[0], W.mean(0), atol=1e-6)


def test_latent_points_follow_the_standard_normal_prior_scale(fitted):
    g, _ = fitted
    Z = g.Z
    assert Z.shape == (18, 2)
    assert np.all(np.abs(Z.mean(0)) < 1.0) and np.all(Z.std(0) < 3.0)


def test_fit_is_deterministic_and_state_round_trips(fitted):
    g, W = fitted
    again = GPLVM(2, max_iter=150).fit(W)
    np.testing.assert_array_equal(again.Z, g.Z)
    loaded = GPLVM.from_state_dict(g.state_dict())
    Zs = np.random.default_rng(1).normal(size=(5, 2))
    for a, b in zip(loaded.decode(Zs), g.decode(Zs), strict=True):
        np.testing.assert_array_equal(a, b)


def test_objective_is_the_gaussian_log_marginal(fitted):
    """The GP marginal likelihood against scipy's multivariate normal, column by column."""
    g, _ = fitted
    Y = g.state_dict()["Y"]
    Z = torch.as_tensor(g.Z)
    ls, s, noise = g._ls, g._s, g._noise
    ours = float(g._log_marginal(Z, Y, ls, s, noise))
    K = (matern32(Z, Z, ls, s) + noise * torch.eye(len(Z), dtype=torch.float64)).numpy()
    ref = sum(multivariate_normal(np.zeros(len(Z)), K).logpdf(Y[:, j].numpy())
              for j in range(Y.shape[1]))
    assert ours == pytest.approx(ref, rel=1e-9)


def test_pca_start_is_deterministic_and_exact_on_linear_data():
    rng = np.random.default_rng(3)
    W = rng.normal(size=(30, 2)) @ rng.normal(size=(2, 10)) + 1.0
    S1, V1 = pca(W, 2)
    S2, V2 = pca(W.copy(), 2)
    np.testing.assert_array_equal(S1, S2)
    np.testing.assert_allclose(S1.std(0), 1.0)
    assert pca_reconstruction_rmse(W, 2) < 1e-10


def test_bad_input_is_rejected():
    with pytest.raises(ModelError, match="latent dimension"):
        GPLVM(5).fit(np.random.default_rng(0).normal(size=(5, 8)))
    with pytest.raises(InputDataError):
        GPLVM(2).fit(np.array([[0.0, np.nan], [1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(InputDataError):
        GPLVM(0)
    with pytest.raises(ModelError):
        GPLVM(2).decode(np.zeros((1, 2)))


def test_the_kernel_is_one_argument_and_is_saved():
    W = np.random.default_rng(3).normal(size=(12, 5))
    g = GPLVM(2, max_iter=20, kernel="matern52").fit(W)
    again = GPLVM.from_state_dict(g.state_dict())
    assert again.kernel_name == "matern52"
    Zs = np.random.default_rng(1).normal(size=(4, 2))
    np.testing.assert_array_equal(again.decode(Zs)[0], g.decode(Zs)[0])
    assert not np.allclose(GPLVM(2, max_iter=20).fit(W).decode(Zs)[0], g.decode(Zs)[0])
