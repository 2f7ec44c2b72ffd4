"""Rank-based fitness shaping (PyBrain's ``TopLinearRanking``), with ties averaged.

Ranks run from 0 (worst) to n - 1 (best). The utility of rank r among n values is
0 for the worst n - m and rises linearly from 0 to 1 over the top m = top_fraction * n
(at least 1). Tied values get the *average utility* of the ranks they share, so a window
of identical fitnesses gives every sample the same mid utility (about top_fraction / 2)
instead of an arbitrary order or zero: a search fed constant rewards keeps moving.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["top_linear", "rank_utilities", "window_utility"]


def _check_top_fraction(top_fraction: float, where: str) -> None:
    if not 0.0 < float(top_fraction) <= 1.0:
        raise ValueError(f"{where}: top_fraction must be in (0, 1], got {top_fraction}")


def top_linear(ranks: Tensor, n: Tensor | int, top_fraction: Tensor | float) -> Tensor:
    """Utility of integer ranks (0 = worst) among ``n`` values; ranks >= n give 0."""
    ranks = torch.as_tensor(ranks)
    dtype = ranks.dtype if ranks.is_floating_point() else torch.get_default_dtype()
    r = ranks.to(dtype)
    n = torch.as_tensor(n, dtype=dtype, device=r.device)
    top = torch.as_tensor(top_fraction, dtype=dtype, device=r.device)
    m = (top * n).clamp(min=1.0)
    cut = n - m
    linear = ((r - cut) / (m - 1.0).clamp(min=1e-12)).clamp(0.0, 1.0)
    only_best = (r >= n - 1).to(dtype)
    u = torch.where(m - 1.0 > 1e-9, linear, only_best)
    return torch.where(r < n, u, torch.zeros_like(u))


def _average_utility(lo: Tensor, eq: Tensor, n: Tensor, size: int, top: Tensor) -> Tensor:
    """Mean of ``top_linear`` over the integer ranks lo .. lo + eq - 1 (vectorized)."""
    r = torch.arange(size, device=lo.device, dtype=n.dtype)
    table = top_linear(r, n.unsqueeze(-1), top.unsqueeze(-1))  # (..., size)
    lo_, hi_ = lo.unsqueeze(-1), (lo + eq - 1).unsqueeze(-1)
    inside = (r >= lo_) & (r <= hi_)
    return (table * inside).sum(-1) / eq.clamp(min=1)


def rank_utilities(fitness: Tensor, top_fraction: float = 0.5) -> Tensor:
    """Utilities of every entry of ``fitness`` (..., n) against the others; higher is better."""
    _check_top_fraction(top_fraction, "rank_utilities")
    if fitness.ndim < 1 or fitness.shape[-1] < 1:
        raise ValueError(f"rank_utilities: expected fitness of shape (..., n), got {fitness.shape}")
    f = fitness.to(torch.float64) if not fitness.is_floating_point() else fitness
    x, w = f.unsqueeze(-1), f.unsqueeze(-2)  # (..., n, 1), (..., 1, n)
    lo = (w < x).sum(-1).to(f.dtype)
    eq = (w == x).sum(-1).to(f.dtype)
    n = torch.full(f.shape[:-1], f.shape[-1], dtype=f.dtype, device=f.device)
    top = torch.as_tensor(top_fraction, dtype=f.dtype, device=f.device).expand(f.shape[:-1])
    size = f.shape[-1]
    flat = _average_utility(
        lo.reshape(-1, size),
        eq.reshape(-1, size),
        n.reshape(-1, 1).expand(-1, size),
        size,
        top.reshape(-1, 1).expand(-1, size),
    )
    return flat.reshape(f.shape)


def window_utility(
    value: Tensor, window: Tensor, valid: Tensor, top_fraction: Tensor | float
) -> Tensor:
    """Utility of ``value`` (...) ranked in ``window`` (..., N) at the ``valid`` (N,) slots.

    The window must already contain ``value`` (PyBrain ranks the newest sample together with
    the window that holds it). Ties get the average utility of the ranks they share.
    """
    n = int(valid.sum())
    return _tied_utility(value, window, valid, _cumulative_table(n, window, top_fraction))


def _cumulative_table(n: int, window: Tensor, top_fraction: Tensor | float) -> Tensor:
    """[0, u(0), u(0) + u(1), ...] for n ranked values (length n + 1)."""
    r = torch.arange(n, dtype=window.dtype, device=window.device)
    table = top_linear(r, n, top_fraction)
    return torch.cat([table.new_zeros(1), table.cumsum(0)])


def _tied_utility(value: Tensor, window: Tensor, valid: Tensor, cum: Tensor) -> Tensor:
    x = value.unsqueeze(-1)
    lo = ((window < x) & valid).sum(-1)
    eq = ((window == x) & valid).sum(-1).clamp(min=1)
    return (cum[lo + eq] - cum[lo]) / eq.to(window.dtype)
