"""Rank decisions that do not depend on the units of the input columns (issue 12)."""

import math

import numpy as np
import pytest
import scipy.linalg
import torch

from torch_sfa import PCA, SFA, FastICA, Whitening
from torch_sfa.errors import ArgumentError

from .conftest import random_walk

#: the scales of the small but genuine columns of the nasty data: variances s^2/12 from
#: 7.5e-7 to 1.3e-4 against the 8.3e6 of the 0..9999 column (relative 1e-13 .. 2e-11)
SMALL = np.geomspace(3e-3, 4e-2, 11)


def nasty(n=10000, d=200, dfc=40, ovl=60, seed=0):
    """MDP's nasty SFA data (test_SFANode.testSFANode_rank_deficit): U(0,1) columns, the
    last dfc of them duplicates of the first dfc, one column 0..n-1, the last dfc + ovl
    columns mixed by an orthogonal matrix; plus 11 genuine columns at small scales.
    Returns (data, the same data without the duplicates (full rank), dfc)."""
    rng = np.random.default_rng(seed)
    dat = rng.random((n, d))
    dat[:, dfc + 1 : dfc + 1 + SMALL.size] *= SMALL
    dat[:, -dfc:] = dat[:, :dfc]
    dat[:, dfc] = np.arange(n)
    full = dat[:, :-dfc].copy()
    m = rng.random((dfc + ovl, dfc + ovl))
    _, mix = np.linalg.eigh(m + m.T)
    dat[:, -(dfc + ovl) :] = dat[:, -(dfc + ovl) :] @ mix
    return dat, full, dfc


def direct_sfa(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 generalized eigenproblem <dx dx^T> v = delta cov v (scipy), ascending."""
    b = np.cov(x.T, ddof=0)
    dx = np.diff(x, axis=0)
    return scipy.linalg.eigh(dx.T @ dx / dx.shape[0], b)


def _abs_corr(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    a = (a - a.mean(0)) / a.std(0, correction=0)
    b = (b - b.mean(0)) / b.std(0, correction=0)
    return ((a * b).mean(0)).abs()


def test_nasty_data_keeps_the_small_genuine_directions():
    dat, full, dfc = nasty()
    sfa = SFA().fit(torch.from_numpy(dat))
    assert int(sfa.rank_deficit) == dfc  # only the duplicates (before: dfc + 11)
    vals, vecs = direct_sfa(full)
    np.testing.assert_allclose(sfa.delta.numpy(), vals, rtol=1e-6, atol=1e-10)
    k = 60
    y = SFA(k).fit(torch.from_numpy(dat))(torch.from_numpy(dat))
    ref = torch.from_numpy((full - full.mean(0)) @ vecs[:, :k])
    assert float(_abs_corr(y, ref).min()) > 1 - 1e-6


@pytest.mark.parametrize("make", [Whitening, PCA])
def test_nasty_data_rank_of_the_covariance_layers(make):
    dat, _, dfc = nasty(n=4000)
    layer = make().fit(torch.from_numpy(dat))
    assert int(layer.rank_deficit) == dfc


def _scaled(seed=0, decades=6):
    """Random-walk columns, 2 constant ones and 2 exact linear dependencies, and column
    scales from 10^-decades to 10^decades."""
    x = random_walk(3000, 8, seed=seed)
    x = torch.cat([x, torch.full((3000, 2), 3.0, dtype=x.dtype)], -1)  # 2 constant pixels
    x = torch.cat([x, x[:, :2] + x[:, 2:4]], -1)  # 2 exact linear dependencies
    scales = torch.logspace(-decades, decades, x.shape[1], dtype=x.dtype)
    return x, scales


# SFA whitens in the standardized basis, so 24 decades of variance are fine; PCA and
# Whitening keep principal axes in the input's units, which float64 resolves over ~12
@pytest.mark.parametrize(("make", "decades"), [(SFA, 6), (Whitening, 3), (PCA, 3)])
def test_rank_is_invariant_to_column_scales(make, decades):
    x, scales = _scaled(decades=decades)
    ref = make().fit(x)
    for s in (scales, scales.flip(0), 1 / scales):
        layer = make().fit(x * s)
        assert int(layer.rank_deficit) == int(ref.rank_deficit) == 4
        if make is SFA:  # the same features up to sign
            y, y_ref = layer(x * s), ref(x)
            assert float(_abs_corr(y, y_ref).min()) > 1 - 1e-8
            torch.testing.assert_close(layer.delta, ref.delta, rtol=1e-7, atol=1e-10)


def test_scaled_columns_match_a_direct_float64_solve():
    x, scales = _scaled(seed=3)
    sfa = SFA().fit(x * scales)
    keep = [0, 1, 2, 3, 4, 5, 6, 7]  # the full-rank columns (no constants, no dependencies)
    vals, _ = direct_sfa(x[:, keep].numpy())
    np.testing.assert_allclose(sfa.delta.numpy(), vals, rtol=1e-7, atol=1e-12)


def test_constant_pixels_have_exact_zero_coefficients():
    x, scales = _scaled()
    for layer in (SFA(), Whitening(), PCA()):
        p = layer.fit(x * scales).projection
        assert bool((p[8:10] == 0).all()), type(layer).__name__


def test_fastica_rank_is_scale_invariant():
    x, scales = _scaled(decades=3)
    ica = FastICA(seed=0, max_iter=2000).fit(x * scales)
    assert ica.projection.shape[1] == 8


@pytest.mark.parametrize("make", [SFA, PCA, Whitening, FastICA])
@pytest.mark.parametrize("tol", [2, math.nan, -1, 1.0, math.inf, "1e-10", True])
def test_rank_tol_validated_in_the_constructor(make, tol):
    with pytest.raises(ArgumentError) as err:
        make(rank_tol=tol)
    assert err.value.name == "rank_tol"


@pytest.mark.parametrize("value", [2.5, "3", 0, -1, True, 3.0])
def test_out_features_validated_in_the_constructor(value):
    with pytest.raises(ArgumentError) as err:
        SFA(value)
    assert err.value.name == "out_features"


def test_rank_tol_zero_keeps_every_non_constant_direction():
    x, _ = _scaled()
    assert int(SFA(rank_tol=0.0).fit(x[:, :10]).rank_deficit) == 2
