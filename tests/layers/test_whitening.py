"""Whitening and PCA against numpy's eigendecomposition."""

import numpy as np
import torch

from torch_sfa import PCA, Whitening

from .conftest import random_walk


def test_whitening_gives_identity_covariance():
    x = random_walk(1000, 6, seed=0) + 50
    w = Whitening(4).fit(x)
    y = w(x)
    np.testing.assert_allclose(y.mean(0).numpy(), 0, atol=1e-9)
    np.testing.assert_allclose(np.cov(y.numpy().T, ddof=0), np.eye(4), atol=1e-9)


def test_pca_matches_numpy_eigh():
    x = random_walk(1000, 6, seed=1)
    p = PCA(3).fit([x[:400], x[400:]])
    vals, vecs = np.linalg.eigh(np.cov(x.numpy().T, ddof=0))
    np.testing.assert_allclose(p.explained_variance.numpy(), vals[::-1][:3], rtol=1e-9)
    ref = vecs[:, ::-1][:, :3]
    proj = p.projection.numpy()
    np.testing.assert_allclose(np.abs(proj.T @ ref), np.eye(3), atol=1e-7)
    np.testing.assert_allclose(p(x).var(0, correction=0).numpy(), vals[::-1][:3], rtol=1e-8)


def test_rank_deficit_reported_for_constant_columns():
    x = torch.cat([random_walk(300, 3), torch.ones(300, 2, dtype=torch.float64)], -1)
    w = Whitening().fit(x)
    assert int(w.rank_deficit) == 2 and w(x).shape == (300, 3)
