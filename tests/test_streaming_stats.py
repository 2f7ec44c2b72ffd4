"""The streaming accumulators of ``torch_sfa.analysis`` against the in-memory functions.

One chunk per sequence: ``slowness`` / ``correlation`` / ``standardization`` to float
rounding. Sequences cut in time blocks: the differences across the cuts are lost, which an
in-memory reference reproduces with episode starts at the cuts (delta); eta keeps the true
mean episode length.
"""

from __future__ import annotations

import math

import pytest
import torch

from torch_sfa import best_correlations, correlation, slowness
from torch_sfa.analysis import ColumnMoments, CorrelationStats, SlownessStats, best_of
from torch_sfa.experiment.features import scaling, standardization
from torch_sfa.experiment.sfa_phase import eta_of, eta_of_stats


def _walk(b: int = 3, t: int = 40, d: int = 5, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Smooth random signals (B, T, D) float64 with a few episode starts (t = 0 always)."""
    g = torch.Generator().manual_seed(seed)
    y = torch.randn(b, t, d, generator=g, dtype=torch.float64).cumsum(1)
    y = y * torch.linspace(0.5, 3.0, d, dtype=torch.float64) + 7.0
    starts = torch.rand(b, t, generator=g) < 0.05
    starts[:, 0] = True
    return y, starts


def _blocks(y: torch.Tensor, starts: torch.Tensor, cuts: list[int]):
    """(chunk, starts, continued) triples of ``y`` cut along time at ``cuts``."""
    edges = [0, *cuts, y.shape[1]]
    return [(y[:, a:b], starts[:, a:b], a > 0) for a, b in zip(edges, edges[1:], strict=False)]


def test_one_chunk_is_slowness():
    y, starts = _walk()
    for s in (starts, None):
        stats = SlownessStats()
        stats.add(y, s)
        delta, eta = slowness(y, episode_starts=s)
        got_delta, got_eta = stats.slowness()
        torch.testing.assert_close(got_delta, delta, rtol=1e-12, atol=0)
        torch.testing.assert_close(got_eta, eta, rtol=1e-12, atol=0)


def test_one_chunk_per_sequence_is_slowness_of_all():
    y, starts = _walk(b=4)
    stats = SlownessStats()
    for i in range(y.shape[0]):
        stats.add(y[i : i + 1], starts[i : i + 1])
    delta, eta = slowness(y, episode_starts=starts)
    torch.testing.assert_close(stats.slowness()[0], delta, rtol=1e-12, atol=0)
    torch.testing.assert_close(stats.slowness()[1], eta, rtol=1e-12, atol=0)
    torch.testing.assert_close(stats.mean, y.reshape(-1, 5).mean(0), rtol=1e-13, atol=0)
    torch.testing.assert_close(stats.var, y.reshape(-1, 5).var(0, correction=0), rtol=1e-12, atol=0)


def test_time_blocks_lose_the_differences_across_their_boundaries():
    y, starts = _walk(t=60)
    cuts = [17, 33, 34]
    stats = SlownessStats()
    for chunk, s, continued in _blocks(y, starts, cuts):
        stats.add(chunk, s, continued=continued)
    forced = starts.clone()
    forced[:, cuts] = True  # the reference drops the same differences
    delta, _ = slowness(y, episode_starts=forced)
    torch.testing.assert_close(stats.slowness()[0], delta, rtol=1e-12, atol=0)
    # eta keeps the true mean episode length (the cuts start no episode)
    t = y.shape[0] * y.shape[1] / int(starts.sum())
    torch.testing.assert_close(
        stats.slowness()[1], t / (2 * math.pi) * delta.sqrt(), rtol=1e-12, atol=0
    )
    assert stats.episodes == int(starts.sum()) and stats.frames == y.numel() // y.shape[-1]
    assert stats.differences == int((~forced[:, 1:]).sum())


def test_continued_chunk_without_starts_adds_no_episode():
    y, _ = _walk(b=2, t=20)
    stats = SlownessStats()
    stats.add(y[:, :8])
    stats.add(y[:, 8:], continued=True)
    assert stats.episodes == 2 and stats.differences == 2 * 18


def test_constant_column_is_nan_and_no_differences_fail():
    y, starts = _walk()
    y[..., 2] = 4.0
    stats = SlownessStats()
    for chunk, s, continued in _blocks(y, starts, [20]):
        stats.add(chunk, s, continued=continued)
    delta, eta = stats.slowness()
    assert math.isnan(delta[2]) and math.isnan(eta[2]) and not delta[[0, 1, 3, 4]].isnan().any()
    empty = SlownessStats()
    empty.add(y[:, :5], torch.ones(3, 5, dtype=torch.bool))
    with pytest.raises(ValueError, match="no time differences"):
        empty.slowness()


def test_moments_do_not_cancel_on_a_large_mean():
    g = torch.Generator().manual_seed(1)
    y = 1e8 + torch.randn(1000, 3, generator=g, dtype=torch.float64)
    m = ColumnMoments()
    for part in y.split(77):
        m.add(part)
    # the data's own rounding is ~1e-8 of the variance; sum - sum of squares would lose all
    torch.testing.assert_close(m.var, y.var(0, correction=0), rtol=1e-6, atol=0)
    torch.testing.assert_close(m.std, y.std(0, correction=0), rtol=1e-6, atol=0)


def test_correlation_over_chunks_is_correlation():
    y, _ = _walk(b=3, t=50, d=6)
    f = y[..., :4]
    d = torch.stack([y[..., 4], -2 * y[..., 0] + y[..., 5], torch.full_like(y[..., 0], 3.0)], -1)
    stats = CorrelationStats()
    for a, b in ((0, 13), (13, 14), (14, 50)):
        stats.add(f[:, a:b], d[:, a:b])
    r = stats.correlation()
    torch.testing.assert_close(r, correlation(f, d), rtol=1e-10, atol=1e-12)
    assert torch.equal(r[2], torch.zeros(4))  # a constant component: r = 0
    idx, best = best_of(r)
    ref_idx, ref_best = best_correlations(f, d)
    assert torch.equal(idx, ref_idx)
    torch.testing.assert_close(best, ref_best, rtol=1e-10, atol=1e-12)


def test_correlation_stats_refuse_mismatched_chunks():
    with pytest.raises(ValueError, match="leading"):
        CorrelationStats().add(torch.zeros(2, 5, 3), torch.zeros(2, 4, 1))
    with pytest.raises(ValueError, match="no data"):
        CorrelationStats().correlation()


def test_standardization_from_running_moments():
    y, _ = _walk(d=4)
    y32 = y.float()
    y32[..., 1] = 2.5  # a constant column: std 1
    m = ColumnMoments()
    for part in y32.split(2, dim=1):
        m.add(part)
    mean, std = scaling(m.mean, m.std, torch.float32)
    ref_mean, ref_std = standardization(y32, True)
    torch.testing.assert_close(mean, ref_mean, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(std, ref_std, rtol=1e-6, atol=0)
    assert std[1] == 1.0 and mean.dtype == std.dtype == torch.float32


def test_eta_of_stats_is_eta_of():
    y, starts = _walk(d=6)
    y32 = y.float()
    y32[..., 3] = 1.0
    stats = SlownessStats()
    stats.add(y32, starts)
    eta, nonconst = eta_of_stats(stats)
    ref_eta, ref_nonconst = eta_of(y32, starts)
    assert torch.equal(nonconst, ref_nonconst) and not nonconst[3]
    torch.testing.assert_close(eta, ref_eta, rtol=1e-6, atol=0)
    assert eta[3] == 0 and eta.dtype == torch.float32
