"""Slowness (Delta, eta), correlation of features with the driving force, and the moving
average that smooths reward curves.

``slowness`` and ``correlation`` take the whole signal at once. ``SlownessStats`` and
``CorrelationStats`` compute the same quantities from a stream of chunks in one pass with
memory of a few float64 numbers per column (the SFA phase streams data too large to hold):
per-chunk moments merged exactly (Chan et al.'s pairwise update, no sum-of-squares
cancellation), and time differences taken within each chunk only, never across chunks,
sequences or episode starts (as the SFA layer does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from .layers.data import as_sequences, check_data, check_starts


def slowness(y: Tensor, episode_starts: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """(delta, eta) per feature of a (..., T, D) signal.

    Each feature is first normalized to zero mean and unit variance (ddof=0, over all
    sequences); delta is the mean squared forward difference (none across sequences or
    episode starts) and eta = T / (2 pi) * sqrt(delta) (Wiskott & Sejnowski 2002): the
    number of oscillations of a sine with the same delta. T is the sequence length, or
    the mean episode length when episode_starts is given. Constant features get NaN.
    Computed in float64, returned in y's dtype.

    Args:
        y: the signal, ``(T, D)`` or ``(..., T, D)`` (leading dims are sequences), T >= 2.
        episode_starts: bool ``(..., T)``; True at t drops the difference across the reset.

    Returns:
        ``(delta, eta)``, each ``(D,)``.

    Raises:
        ValueError: fewer than 2 time steps, starts of the wrong shape, or no time
            differences left.

    Examples:
        ```python
        import math
        import torch
        import torch_sfa

        t = torch.linspace(0, 2 * math.pi, 1000, dtype=torch.float64)
        delta, eta = torch_sfa.slowness(torch.stack([torch.sin(t), torch.sin(5 * t)], -1))
        # one and five oscillations over the sequence
        assert torch.allclose(eta, torch.tensor([1.0, 5.0], dtype=eta.dtype), atol=0.01)
        ```
    """
    y = check_data("slowness", y, min_time=2)
    starts = check_starts("slowness", episode_starts, y)
    y3, s3 = as_sequences(y.to(torch.float64), starts)
    flat = y3.reshape(-1, y3.shape[-1])
    std = flat.std(0, correction=0)
    z = (y3 - flat.mean(0)) / std
    dz = z[:, 1:] - z[:, :-1]
    t = y3.shape[1]
    if s3 is not None:
        keep = ~s3[:, 1:]
        dz = dz[keep]
        t = y3.shape[0] * t / (y3.shape[0] + int(s3[:, 1:].sum()))
    else:
        dz = dz.reshape(-1, dz.shape[-1])
    if dz.shape[0] == 0:
        raise ValueError("slowness: no time differences: every step is an episode start")
    delta = (dz * dz).mean(0)
    delta[std == 0] = float("nan")
    return delta.to(y.dtype), _eta(delta, t).to(y.dtype)


def _eta(delta: Tensor, t: float) -> Tensor:
    """eta = T / (2 pi) * sqrt(delta): the oscillations of a sine of length T with this delta."""
    return t / (2 * math.pi) * delta.sqrt()


def correlation(features: Tensor, driving_force: Tensor) -> Tensor:
    """Pearson r (F, K) between each driving-force component and each feature, over all
    samples of (..., T, K) and (..., T, F). Constant signals give r = 0.

    Args:
        features: ``(..., T, K)``.
        driving_force: ``(..., T, F)``, the same leading dims.

    Returns:
        ``r`` ``(F, K)`` in the dtype of ``features``: ``r[f, k]`` correlates component f
        with feature k.

    Raises:
        ValueError: the leading dims differ.
    """
    f = check_data("correlation", features)
    d = check_data("correlation", driving_force)
    if f.shape[:-1] != d.shape[:-1]:
        raise ValueError(
            f"correlation: features {tuple(f.shape)} and driving_force {tuple(d.shape)} must "
            "share their leading (..., T) dims"
        )
    f = f.reshape(-1, f.shape[-1]).to(torch.float64)
    d = d.reshape(-1, d.shape[-1]).to(torch.float64)
    f = f - f.mean(0)
    d = d - d.mean(0)
    return _pearson(d.T @ f, d.norm(dim=0), f.norm(dim=0)).to(features.dtype)


def _pearson(cross: Tensor, dn: Tensor, fn: Tensor) -> Tensor:
    """r (F, K) from the centered cross products and the columns' centered norms; 0 where
    either side is constant, clamped to [-1, 1] against rounding."""
    r = cross / (dn[:, None] * fn[None, :])
    r = torch.where((dn[:, None] > 0) & (fn[None, :] > 0), r, torch.zeros_like(r))
    return r.clamp(-1, 1)


def best_correlations(features: Tensor, driving_force: Tensor) -> tuple[Tensor, Tensor]:
    """For each driving-force component: the index of the feature with the largest |r|
    and that (signed) r. Returns (idx (F,), corr (F,)).

    Args:
        features: ``(..., T, K)``.
        driving_force: ``(..., T, F)``.

    Returns:
        ``(idx, corr)``: ``idx`` ``(F,)`` long, the best feature per component (the first on
        ties); ``corr`` ``(F,)``, its signed Pearson r.
    """
    return best_of(correlation(features, driving_force))


def best_of(r: Tensor) -> tuple[Tensor, Tensor]:
    """Per row of r (F, K): the column of the largest |r| (the first on ties) and its r."""
    idx = r.abs().argmax(1)
    return idx, r.gather(1, idx[:, None]).squeeze(1)


def _flat64(y: Tensor) -> Tensor:
    """(..., D) -> (N, D) float64 samples."""
    return y.reshape(-1, y.shape[-1]).to(torch.float64)


@dataclass
class ColumnMoments:
    """Running count, mean and centered sum of squares (m2) per column, float64.

    ``add`` merges a chunk's own moments with Chan et al.'s pairwise update, so the result
    is the two-pass mean and variance up to rounding, whatever the chunk sizes.
    """

    count: int = 0
    mean: Tensor | None = None  # (D,) float64
    m2: Tensor | None = None  # (D,) float64: sum of squared deviations from the mean

    def add(self, y: Tensor) -> None:
        """Add the samples of a (..., D) chunk (every leading dim is a sample dim)."""
        flat = _flat64(y)
        n = flat.shape[0]
        if n == 0:
            return
        mean = flat.mean(0)
        m2 = flat.var(0, correction=0) * n
        if self.mean is None or self.m2 is None:
            self.count, self.mean, self.m2 = n, mean, m2
            return
        total = self.count + n
        shift = mean - self.mean
        self.m2 = self.m2 + m2 + shift * shift * (self.count * n / total)
        self.mean = self.mean + shift * (n / total)
        self.count = total

    def _ready(self, name: str) -> tuple[Tensor, Tensor]:
        if self.mean is None or self.m2 is None:
            raise ValueError(f"{name}: no data was added")
        return self.mean, self.m2

    @property
    def var(self) -> Tensor:
        """Per-column variance (ddof 0), float64."""
        _, m2 = self._ready("ColumnMoments.var")
        return m2 / self.count

    @property
    def std(self) -> Tensor:
        """Per-column standard deviation (ddof 0), float64."""
        return self.var.sqrt()


@dataclass
class SlownessStats(ColumnMoments):
    """``slowness`` of a stream of (..., T, D) chunks: moments, plus the squared forward
    differences within each chunk that cross no episode start.

    delta = mean(dy^2) / var (the mean squared difference of the standardized signal, as
    ``slowness``); eta uses the mean episode length: frames / episodes, where every
    chunk's first frame starts an episode unless ``continued=True`` is passed to ``add``
    (the chunk continues the previous one's sequences: its first frame starts an episode
    only where its episode starts say so). The difference into a continued chunk's first
    frame is lost; a stream of one chunk per sequence gives ``slowness`` exactly up to
    rounding.
    """

    frames: int = 0
    episodes: int = 0
    differences: int = 0
    diff_sq: Tensor | None = None  # (D,) float64 sum of kept squared differences

    def add(self, y: Tensor, starts: Tensor | None = None, *, continued: bool = False) -> None:
        """Add a (..., T, D) chunk with its (..., T) bool episode starts (or None)."""
        y = check_data("SlownessStats", y)
        starts = check_starts("SlownessStats", starts, y)
        y3, s3 = as_sequences(y, starts)
        y64 = y3.to(torch.float64)
        super().add(y64)
        b, t = y3.shape[0], y3.shape[1]
        dy = torch.diff(y64, dim=1)
        if s3 is None:
            self.differences += b * (t - 1)
            self.episodes += 0 if continued else b
        else:
            keep = ~s3[:, 1:]
            dy.mul_(keep[..., None])
            self.differences += int(keep.sum())
            self.episodes += int(s3[:, 1:].sum()) + (int(s3[:, 0].sum()) if continued else b)
        sq = dy.square_().sum((0, 1))
        self.diff_sq = sq if self.diff_sq is None else self.diff_sq + sq
        self.frames += b * t

    def slowness(self) -> tuple[Tensor, Tensor]:
        """(delta, eta) per column, float64; constant columns get NaN, as ``slowness``."""
        if self.diff_sq is None or self.differences == 0:
            raise ValueError("slowness: no time differences: every step is an episode start")
        var = self.var
        delta = self.diff_sq / self.differences / var
        delta[var == 0] = float("nan")
        return delta, _eta(delta, self.frames / max(1, self.episodes))


@dataclass
class CorrelationStats:
    """``correlation`` of a stream of (features (..., T, K), driving force (..., T, F)) chunk
    pairs: the marginal moments and the centered cross products, merged per chunk."""

    features: ColumnMoments = field(default_factory=ColumnMoments)
    driving_force: ColumnMoments = field(default_factory=ColumnMoments)
    cross: Tensor | None = None  # (F, K) float64: sum of (d - mean_d)(f - mean_f)

    def add(self, features: Tensor, driving_force: Tensor) -> None:
        """Add one chunk pair sharing its leading (..., T) dims."""
        f = check_data("CorrelationStats", features)
        d = check_data("CorrelationStats", driving_force)
        if f.shape[:-1] != d.shape[:-1]:
            raise ValueError(
                f"CorrelationStats: features {tuple(f.shape)} and driving_force "
                f"{tuple(d.shape)} must share their leading (..., T) dims"
            )
        f64, d64 = _flat64(f), _flat64(d)
        fm, dm = f64.mean(0), d64.mean(0)
        cross = (d64 - dm).T @ (f64 - fm)
        if self.cross is not None:
            old_f, _ = self.features._ready("CorrelationStats")
            old_d, _ = self.driving_force._ready("CorrelationStats")
            n_old, n = self.features.count, f64.shape[0]
            shift = torch.outer(dm - old_d, fm - old_f)
            cross = self.cross + cross + shift * (n_old * n / (n_old + n))
        self.cross = cross
        self.features.add(f64)
        self.driving_force.add(d64)

    def correlation(self) -> Tensor:
        """Pearson r (F, K), float64 (``correlation``'s rules for constant signals)."""
        if self.cross is None:
            raise ValueError("CorrelationStats: no data was added")
        _, dm2 = self.driving_force._ready("CorrelationStats")
        _, fm2 = self.features._ready("CorrelationStats")
        return _pearson(self.cross, dm2.sqrt(), fm2.sqrt())


def moving_average(y: Tensor, window: int) -> Tensor:
    """Trailing moving average along the last dim, same shape as ``y``: entry i is the mean
    of ``y[..., max(0, i - window + 1) : i + 1]`` (fewer values at the start).

    The thesis low-pass filters its reward curves (figures 4.9, 4.10, 4.15, 4.16) without
    saying how. A trailing window uses no later episodes, so the last point is the mean of
    the last ``window`` episodes (the run's final level) and nothing is shifted or padded.
    Computed in float64, returned in y's dtype when it is floating (float64 otherwise).
    """
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ValueError(f"moving_average: window must be an integer >= 1, got {window!r}")
    t = y.shape[-1] if y.ndim else 0
    if window == 1 or t < 2:
        return y
    c = torch.nn.functional.pad(y.to(torch.float64).cumsum(-1), (1, 0))
    n = torch.arange(1, t + 1, device=y.device)
    lo = (n - window).clamp(min=0)
    out = (c[..., n] - c[..., lo]) / (n - lo)
    return out.to(y.dtype) if y.is_floating_point() else out
