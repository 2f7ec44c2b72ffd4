"""Slowness (Delta, eta), correlation of features with the driving force, and the moving
average that smooths reward curves."""

from __future__ import annotations

import math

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
    eta = t / (2 * math.pi) * delta.sqrt()
    return delta.to(y.dtype), eta.to(y.dtype)


def correlation(features: Tensor, driving_force: Tensor) -> Tensor:
    """Pearson r (F, K) between each driving-force component and each feature, over all
    samples of (..., T, K) and (..., T, F). Constant signals give r = 0."""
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
    fn, dn = f.norm(dim=0), d.norm(dim=0)
    r = (d.T @ f) / (dn[:, None] * fn[None, :])
    r = torch.where((dn[:, None] > 0) & (fn[None, :] > 0), r, torch.zeros_like(r))
    return r.clamp(-1, 1).to(features.dtype)


def best_correlations(features: Tensor, driving_force: Tensor) -> tuple[Tensor, Tensor]:
    """For each driving-force component: the index of the feature with the largest |r|
    and that (signed) r. Returns (idx (F,), corr (F,))."""
    r = correlation(features, driving_force)
    idx = r.abs().argmax(1)
    return idx, r.gather(1, idx[:, None]).squeeze(1)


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
