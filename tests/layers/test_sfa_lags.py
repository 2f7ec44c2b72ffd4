"""SFA's tie-breaking lags (`torch_sfa.layers.lags`): the Jacobi joint diagonalizer against
a known common eigenbasis, the lagged moments against a direct float64 sum (chunks and
episode starts), two equally slow sources split by their lags where SFA alone leaves them
mixed, a unique SFA solution left as it is, and the errors."""

from __future__ import annotations

import math

import pytest
import torch

import torch_sfa
from torch_sfa.errors import ArgumentError
from torch_sfa.layers.lags import LaggedMoments, joint_diagonalizer


def _corr(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(torch.corrcoef(torch.stack((a.flatten(), b.flatten())))[0, 1])


def _equally_slow(t: int = 40000, flip: int = 20, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """Two +-1 sources that flip equally often (every ``flip`` steps on average), one
    periodically and one at random times: the same one-step slowness, but at lag ``flip``
    the square wave's autocorrelation is -1 and the telegraph's about (1 - 2/flip)^flip.
    Returned mixed by a 30 degree rotation, beside a fast sinusoid: (x (1, t, 3), sources
    (t, 2))."""
    g = torch.Generator().manual_seed(seed)
    time = torch.arange(t, dtype=torch.float64)
    square = torch.where((time // flip) % 2 == 0, 1.0, -1.0).to(torch.float64)
    flips = torch.rand(t, generator=g, dtype=torch.float64) < 1 / flip
    telegraph = 1 - 2 * (flips.cumsum(0) % 2).to(torch.float64)
    sources = torch.stack((square, telegraph), -1)
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    rot = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    fast = torch.sin(2.1 * time)[:, None]
    return torch.cat((sources @ rot, fast), -1)[None], sources


def test_joint_diagonalizer_recovers_a_common_eigenbasis():
    g = torch.Generator().manual_seed(1)
    q, _ = torch.linalg.qr(torch.randn(6, 6, generator=g, dtype=torch.float64))
    diags = torch.randn(4, 6, generator=g, dtype=torch.float64)
    mats = q @ torch.diag_embed(diags) @ q.T
    v = joint_diagonalizer(mats)
    torch.testing.assert_close(v.T @ v, torch.eye(6, dtype=torch.float64))
    out = v.T @ mats @ v
    off = out - torch.diag_embed(out.diagonal(dim1=-2, dim2=-1))
    assert float(off.abs().max()) < 1e-10
    # each column of v is a column of q up to sign
    assert torch.allclose((q.T @ v).abs().max(0).values, torch.ones(6, dtype=torch.float64))


def test_lagged_moments_equal_a_direct_sum_within_chunks_and_episodes():
    g = torch.Generator().manual_seed(2)
    x = torch.randn(3, 50, 4, generator=g, dtype=torch.float64).cumsum(1)
    starts = torch.zeros(3, 50, dtype=torch.bool)
    starts[1, 17] = starts[2, 30] = True
    lags = (2, 5)
    shift = x[:, :10].reshape(-1, 4).mean(0)
    mom = LaggedMoments.empty(lags, shift)
    for a, b in ((0, 20), (20, 50)):  # two chunks: no pair crosses the boundary at 20
        mom.add(x[:, a:b] - shift, starts[:, a:b], first=0)
    mean = x.reshape(-1, 4).mean(0)
    got = mom.covariances(mean, "test")
    for i, lag in enumerate(lags):
        pairs = []
        for n in range(3):
            for t in range(50):
                same_chunk = (t < 20) == (t - lag < 20)
                if t - lag >= 0 and same_chunk and not starts[n, t - lag + 1 : t + 1].any():
                    pairs.append((x[n, t] - mean, x[n, t - lag] - mean))
        a = torch.stack([p[0] for p in pairs])
        b = torch.stack([p[1] for p in pairs])
        ref = (a.T @ b + b.T @ a) / (2 * len(pairs))
        assert mom.count[i] == len(pairs)
        torch.testing.assert_close(got[i], ref, rtol=1e-10, atol=1e-12)


def test_blocks_overlapping_by_the_largest_lag_count_each_pair_once(monkeypatch):
    """SFA's own block loop over a long chunk (forced small) gives the one-block sums."""
    g = torch.Generator().manual_seed(3)
    x = torch.randn(2, 300, 3, generator=g, dtype=torch.float64).cumsum(1)
    whole = torch_sfa.SFA(2, lags=(7, 20)).fit(x)
    monkeypatch.setattr("torch_sfa.layers.sfa._BLOCK_ELEMENTS", 2 * 3 * 25)  # 25-step blocks
    blocked = torch_sfa.SFA(2, lags=(7, 20)).fit(x)
    torch.testing.assert_close(blocked.projection, whole.projection, rtol=1e-9, atol=1e-11)


def test_lags_split_two_equally_slow_sources_that_sfa_leaves_mixed():
    x, sources = _equally_slow()
    plain = torch_sfa.SFA(2).fit(x)
    assert abs(float(plain.delta[1] / plain.delta[0]) - 1) < 0.05  # equally slow
    split = torch_sfa.SFA(2, lags=(20,)).fit(x)
    y = split(x)[0]
    r = torch.tensor([[abs(_corr(y[:, i], sources[:, j])) for j in range(2)] for i in range(2)])
    assert float(r.max(1).values.min()) > 0.99  # each output is one source
    assert float(r.max(0).values.min()) > 0.99  # and each source comes out
    y0 = plain(x)[0]
    mixed = max(abs(_corr(y0[:, i], sources[:, j])) for i in range(2) for j in range(2))
    assert mixed < 0.99  # SFA alone keeps the 30 degree mixture (up to its own rotation)
    # the same subspace, still white, delta sorted and the traces equal
    yy = torch.cat((y, y0), -1)
    cov = torch.cov(yy.T, correction=0)
    torch.testing.assert_close(cov[:2, :2], torch.eye(2, dtype=torch.float64), atol=1e-8, rtol=0)
    proj = cov[:2, 2:] @ cov[2:, 2:].inverse() @ cov[2:, :2]
    torch.testing.assert_close(proj, torch.eye(2, dtype=torch.float64), atol=1e-8, rtol=0)
    assert bool((split.delta[1:] >= split.delta[:-1]).all())
    torch.testing.assert_close(split.delta.sum(), plain.delta.sum(), rtol=1e-9, atol=0)
    dy = y[1:] - y[:-1]
    torch.testing.assert_close(dy.square().mean(0), split.delta, rtol=1e-6, atol=1e-9)


def test_a_unique_solution_is_kept():
    """Sources of distinct slowness and uncorrelated at every lag (whole periods of
    sinusoids): the lags agree with SFA's basis, so it stays."""
    t = 20 * math.pi * torch.arange(8000, dtype=torch.float64) / 8000
    x = torch.stack(
        (torch.sin(t) + 0.3 * torch.sin(7 * t), torch.sin(7 * t), torch.sin(31 * t)), -1
    )
    plain = torch_sfa.SFA(2).fit(x)
    lagged = torch_sfa.SFA(2, lags=(3,)).fit(x)
    for i in range(2):
        assert abs(_corr(plain(x)[:, i], lagged(x)[:, i])) > 0.9999


def test_difference_sfa_passes_its_lags_and_saves_nothing_new():
    layer = torch_sfa.DifferenceSFA(2, keep=1, lags=[10, 5])
    assert layer.lags == (5, 10) and "lags=(5, 10)" in repr(layer)
    x, _ = _equally_slow(t=2000)
    layer.fit(x)
    fresh = torch_sfa.DifferenceSFA(2, keep=1, lags=(5, 10))
    fresh.load_state_dict(layer.state_dict())
    assert torch.equal(fresh(x), layer(x))


@pytest.mark.parametrize("lags", [(1,), (0,), (3, 3), (2.5,), "5", 5, (True,)])
def test_bad_lags_are_refused_naming_the_argument(lags):
    with pytest.raises(ArgumentError, match="lags"):
        torch_sfa.SFA(2, lags=lags)


def test_sequences_shorter_than_a_lag_are_an_error_naming_it():
    x = torch.randn(8, 10, 3, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"SFA: no pairs of samples at lags \[12\]"):
        torch_sfa.SFA(2, lags=(3, 12)).fit(x)


def test_lag_outputs_rotate_only_the_slowest_outputs():
    """Two mixed pairs of equally slow sources, one pair slower than the other: with
    ``lag_outputs=2`` only the slower pair is split, and the faster pair's outputs are
    plain SFA's to the bit; without it both pairs are split."""
    slow, slow_sources = _equally_slow(flip=20, seed=0)
    fast, fast_sources = _equally_slow(flip=6, seed=3)
    x = torch.cat((slow[..., :2], fast), -1)  # 2 slow, 2 faster, 1 sinusoid
    plain = torch_sfa.SFA(4).fit(x)
    head = torch_sfa.SFA(4, lags=(6, 20), lag_outputs=2).fit(x)
    both = torch_sfa.SFA(4, lags=(6, 20)).fit(x)

    def split(layer: torch_sfa.SFA, cols: slice, sources: torch.Tensor) -> float:
        y = layer(x)[0, :, cols]
        r = torch.tensor([[abs(_corr(y[:, i], sources[:, j])) for j in range(2)] for i in range(2)])
        return float(r.max(1).values.min())

    assert split(plain, slice(0, 2), slow_sources) < 0.99  # SFA leaves both pairs mixed
    assert split(head, slice(0, 2), slow_sources) > 0.99
    assert torch.equal(head.projection[:, 2:], plain.projection[:, 2:])
    torch.testing.assert_close(head.delta[2:], plain.delta[2:], rtol=1e-9, atol=0)
    assert split(plain, slice(2, 4), fast_sources) < 0.99  # the faster pair stays mixed
    assert split(both, slice(2, 4), fast_sources) > 0.99  # unless every output is rotated
    assert bool((head.delta[1:] >= head.delta[:-1]).all())
    assert "lag_outputs=2" in repr(head)


@pytest.mark.parametrize("lag_outputs", [1, 0, 2.5, True, "3"])
def test_bad_lag_outputs_are_refused_naming_the_argument(lag_outputs):
    with pytest.raises(ArgumentError, match="lag_outputs"):
        torch_sfa.SFA(4, lags=(5,), lag_outputs=lag_outputs)


def test_lag_outputs_without_lags_are_refused():
    with pytest.raises(ArgumentError, match="lag_outputs.*needs lags"):
        torch_sfa.SFA(4, lag_outputs=2)
