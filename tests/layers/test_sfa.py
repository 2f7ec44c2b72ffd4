"""SFA against the Wiskott-Sejnowski toy problem, a direct scipy solve and its properties."""

import numpy as np
import pytest
import scipy.linalg
import torch
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from torch_sfa import PCA, SFA, FastICA, QuadraticExpansion, Whitening, fit

from .conftest import random_walk

PROPS = settings(max_examples=20, deadline=None)


def _cov0(y):
    y = y.reshape(-1, y.shape[-1])
    yc = y - y.mean(0)
    return yc.T @ yc / y.shape[0]


def _align(a, b):
    """Flip columns of b to match the signs of a."""
    return b * torch.sign((a * b).sum(0))


def test_wiskott_sejnowski_toy_problem():
    t = torch.linspace(0, 2 * torch.pi, 5000, dtype=torch.float64)
    x = torch.stack([torch.sin(t) + torch.cos(11 * t) ** 2, torch.cos(11 * t)], -1)
    model = fit(torch.nn.Sequential(QuadraticExpansion(), SFA(1)), x)
    y = model(x)[:, 0]
    r = torch.corrcoef(torch.stack([y, torch.sin(t)]))[0, 1]
    assert abs(float(r)) > 0.99


def test_matches_scipy_generalized_eigenproblem():
    x = random_walk(3000, 6, seed=1)
    sfa = SFA().fit(x)
    xn = x.numpy()
    b = np.cov(xn.T, ddof=0)
    dx = np.diff(xn, axis=0)
    a = dx.T @ dx / dx.shape[0]
    vals, vecs = scipy.linalg.eigh(a, b)
    np.testing.assert_allclose(sfa.delta.numpy(), vals, rtol=1e-8, atol=1e-12)
    ref = torch.from_numpy(vecs)
    np.testing.assert_allclose(_align(ref, sfa.projection).numpy(), vecs, rtol=1e-6, atol=1e-8)


@PROPS
@given(seed=st.integers(0, 10_000), d=st.integers(1, 6), k=st.integers(1, 6))
def test_outputs_white_and_delta_ascending(seed, d, k):
    k = min(k, d)
    x = random_walk(400, d, seed=seed, batch=2)
    sfa = SFA(k).fit(x)
    y = sfa(x)
    assert y.shape == (2, 400, k)
    torch.testing.assert_close(
        y.reshape(-1, k).mean(0), torch.zeros(k, dtype=y.dtype), atol=1e-9, rtol=0
    )
    torch.testing.assert_close(_cov0(y), torch.eye(k, dtype=y.dtype), atol=1e-8, rtol=0)
    assert bool((sfa.delta[1:] >= sfa.delta[:-1]).all())
    dy = y[:, 1:] - y[:, :-1]
    torch.testing.assert_close((dy**2).reshape(-1, k).mean(0), sfa.delta, rtol=1e-7, atol=1e-10)


@PROPS
@given(seed=st.integers(0, 10_000))
def test_affine_invariance_up_to_sign(seed):
    x = random_walk(600, 4, seed=seed)
    g = torch.Generator().manual_seed(seed + 1)
    a = torch.randn(4, 4, generator=g, dtype=torch.float64) + 3 * torch.eye(4, dtype=torch.float64)
    b = torch.randn(4, generator=g, dtype=torch.float64) * 100
    # invariance needs an unambiguous rank: a near-singular random mix (seed 1822: an
    # eigenvalue 5e-10 of the correlation matrix, 4e-11 after the map) is near rank_tol
    for z in (x, x @ a + b):
        ev = torch.linalg.eigvalsh(torch.corrcoef(z.T))
        assume(float(ev[0]) > 1e-6 * float(ev[-1]))
    y1 = SFA().fit(x)(x)
    y2 = SFA().fit(x @ a + b)(x @ a + b)
    torch.testing.assert_close(_align(y1, y2), y1, atol=1e-6, rtol=1e-6)


@PROPS
@given(seed=st.integers(0, 10_000), cuts=st.lists(st.integers(2, 298), max_size=4, unique=True))
def test_chunked_equals_one_shot_with_starts_at_cuts(seed, cuts):
    x = random_walk(300, 5, seed=seed)
    cuts = sorted(c for c in cuts if c >= 2 and 300 - c >= 2)
    bounds = [0, *[c for i, c in enumerate(cuts) if c - ([0, *cuts][i]) >= 2], 300]
    chunks = [x[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
    chunked = SFA()
    for c in chunks:
        chunked.partial_fit(c)
    chunked.finalize()
    starts = torch.zeros(300, dtype=torch.bool)
    starts[torch.tensor(bounds[1:-1], dtype=torch.long)] = True
    one_shot = SFA().fit(x, episode_starts=starts)
    # a 2-sample first chunk shifts by a poor mean: on a mix with cond(cov) ~ 3e8 (seed 212)
    # the two sums then differ by ~cond * eps
    torch.testing.assert_close(chunked.delta, one_shot.delta, rtol=1e-6, atol=1e-12)
    torch.testing.assert_close(
        _align(one_shot.projection, chunked.projection), one_shot.projection, rtol=1e-6, atol=1e-8
    )


@PROPS
@given(seed=st.integers(0, 10_000), where=st.lists(st.integers(1, 199), min_size=1, max_size=5))
def test_episode_starts_drop_exactly_the_crossing_differences(seed, where):
    x = random_walk(200, 3, seed=seed)
    starts = torch.zeros(200, dtype=torch.bool)
    starts[torch.tensor(where)] = True
    sfa = SFA().fit(x, episode_starts=starts)
    keep = ~starts[1:]
    dx = (x[1:] - x[:-1])[keep]
    b = np.cov(x.numpy().T, ddof=0)
    a = (dx.T @ dx / dx.shape[0]).numpy()
    vals = scipy.linalg.eigh(a, b, eigvals_only=True)
    np.testing.assert_allclose(sfa.delta.numpy(), vals, rtol=1e-8, atol=1e-12)


@PROPS
@given(seed=st.integers(0, 10_000))
@example(seed=6389)  # the nearly collinear walk a CI run drew
def test_float32_matches_float64_with_pixel_range_mean(seed):
    g = torch.Generator().manual_seed(seed)
    x = random_walk(2000, 6, seed=seed)
    x = (x - x.min()) / (x.max() - x.min()) * 200 + 20 + torch.rand(6, generator=g, dtype=x.dtype)
    x32 = x.float()
    s64 = SFA(3).fit(x32.double())
    s32 = SFA(3).fit(x32)
    y64 = s64(x32.double())
    y32 = s32(x32)
    assert y32.dtype == torch.float32
    # what a float32 forward can promise: the rounding bound of (x - mean) @ projection,
    # (D + 2) eps sum_i |x_i - mean_i| |w_ij| (Higham). A nearly collinear walk (seed 6389:
    # correlation condition 1.2e9) has large, cancelling coefficients and needs all of it;
    # a typical walk's bound is about 1e-4.
    eps = torch.finfo(torch.float32).eps
    terms = (x32.double().abs().amax(0) + s64.mean.abs())[:, None] * s64.projection.abs()
    atol = (x.shape[-1] + 2) * eps * float(terms.sum(0).max())
    torch.testing.assert_close(_align(y64, y32.double()), y64, atol=atol, rtol=0)
    # a float64 layer applied to float32 data computes in float32 and agrees
    torch.testing.assert_close(s64(x32).double(), y64, atol=atol, rtol=0)


def test_constant_inputs_are_dropped_and_reported():
    x = random_walk(500, 4, seed=3)
    x = torch.cat([x, torch.full((500, 3), 7.0, dtype=x.dtype)], -1)
    sfa = SFA().fit(x)
    assert int(sfa.rank_deficit) == 3
    assert sfa.projection.shape == (7, 4)
    y = sfa(x)
    assert bool(torch.isfinite(y).all())
    torch.testing.assert_close(_cov0(y), torch.eye(4, dtype=y.dtype), atol=1e-8, rtol=0)


def test_too_many_features_suggests_noise():
    x = torch.cat([random_walk(300, 2), torch.zeros(300, 3, dtype=torch.float64)], -1)
    with pytest.raises(ValueError, match="SFA.*Noise"):
        SFA(4).fit(x)


@pytest.mark.parametrize("make", [SFA, PCA, Whitening, FastICA])
def test_clip_makes_out_features_an_upper_bound(make):
    x = torch.cat([random_walk(400, 3, seed=5), torch.zeros(400, 2, dtype=torch.float64)], -1)
    with pytest.raises(ValueError, match=f"{make.__name__}.*usable rank 3.*clip=True"):
        make(4).fit(x)
    layer = make(4, clip=True).fit(x)
    y = layer(x)
    assert y.shape == (400, 3)
    assert bool(torch.isfinite(y).all())
    assert make(2, clip=True).fit(x)(x).shape == (400, 2)


def test_sign_convention_largest_coefficient_positive_and_deterministic():
    x = random_walk(500, 5, seed=4)
    p = SFA().fit(x).projection
    idx = p.abs().argmax(0)
    assert bool((p[idx, torch.arange(5)] > 0).all())
    torch.testing.assert_close(SFA().fit(x).projection, p, rtol=0, atol=0)
    torch.testing.assert_close(SFA().fit(x.flip(0)).projection, p, rtol=1e-6, atol=1e-8)


def test_three_d_input_is_independent_sequences():
    x = random_walk(200, 3, seed=5, batch=3)
    sfa = SFA().fit(x)
    ref = SFA().fit(list(x))
    torch.testing.assert_close(sfa.delta, ref.delta, rtol=1e-8, atol=1e-12)


def test_block_accumulation_matches(monkeypatch):
    import torch_sfa.layers.sfa as sfa_mod

    x = random_walk(300, 4, seed=6, batch=2)
    ref = SFA().fit(x)
    monkeypatch.setattr(sfa_mod, "_BLOCK_ELEMENTS", 37)
    blocked = SFA().fit(x)
    torch.testing.assert_close(blocked.delta, ref.delta, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(blocked.projection, ref.projection, rtol=1e-7, atol=1e-9)


def test_float32_matmul_option_close():
    x = random_walk(1000, 8, seed=7).float()
    ref = SFA(4).fit(x)
    fast = SFA(4, matmul_dtype=torch.float32).fit(x)
    torch.testing.assert_close(fast.delta, ref.delta, rtol=1e-3, atol=1e-6)
