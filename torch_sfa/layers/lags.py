"""Lagged covariances and their joint diagonalization: how `SFA(lags=...)` breaks ties.

SFA's solution is unique only up to rotations among outputs that are equally slow. Two
sources that change about equally often come out as any rotation of each other: on Pong,
the ball's two directions, which flip at bounces (docs/results.md, "Temporal features").
Their covariances at longer lags still tell them apart when they flip on different time
scales. So the outputs are rotated, within the subspace SFA keeps, to diagonalize jointly
the one-step difference covariance (SFA's own objective) and the covariances at the given
lags. This is TDSEP's criterion (Ziehe & Mueller 1998) restricted to the slow subspace, as
in the independent SFA of Blaschke, Zito & Wiskott (2007). The outputs stay white and span
the same subspace; where SFA's solution is unique and the lags agree with it, it is kept.

`LaggedMoments` accumulates the pairs (x_t, x_(t-l)) in bounded blocks, never across an
episode start or a chunk; `joint_diagonalizer` is the Jacobi method of Cardoso &
Souloumiac (1996) for real symmetric matrices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from .linalg import column_sum, symmetric_part

__all__ = ["LaggedMoments", "joint_diagonalizer", "tie_break"]


@dataclass
class LaggedMoments:
    """Float64 sums over the pairs (x_t, x_(t-l)) of each lag l, shifted by ``shift``.

    A pair is kept when both steps are in one chunk and no episode starts in (t-l, t].
    """

    lags: tuple[int, ...]
    shift: Tensor  # (D,) the samples' shift (SFA's `Moments.shift`)
    cross: Tensor  # (L, D, D) sum of x_t x_(t-l)^T
    later: Tensor  # (L, D) sum of x_t
    earlier: Tensor  # (L, D) sum of x_(t-l)
    count: list[int]  # pairs per lag

    @classmethod
    def empty(cls, lags: tuple[int, ...], shift: Tensor) -> LaggedMoments:
        n, d = len(lags), shift.shape[0]
        zeros = torch.zeros(n, d, dtype=torch.float64, device=shift.device)
        cross = torch.zeros(n, d, d, dtype=torch.float64, device=shift.device)
        return cls(lags, shift, cross, zeros, zeros.clone(), [0] * n)

    def add(self, xs: Tensor, starts: Tensor | None, first: int) -> None:
        """Add the pairs of shifted samples xs (N, T, D) whose later step is at ``first`` or
        after (the steps before it overlap a block already added)."""
        t = xs.shape[1]
        seg = None if starts is None else starts.cumsum(1)  # episodes begun so far
        for i, lag in enumerate(self.lags):
            lo = max(first, lag)
            if lo >= t:
                continue
            a, b = xs[:, lo:], xs[:, lo - lag : t - lag]
            if seg is not None:
                same = seg[:, lo:] == seg[:, lo - lag : t - lag]
                a, b = a[same], b[same]
            else:
                a, b = a.reshape(-1, a.shape[-1]), b.reshape(-1, b.shape[-1])
            self.cross[i] += (a.T @ b).to(torch.float64)
            self.later[i] += column_sum(a)
            self.earlier[i] += column_sum(b)
            self.count[i] += a.shape[0]

    def covariances(self, mean: Tensor, owner: str) -> Tensor:
        """(L, D, D): the symmetrized lag-l covariance of the samples about ``mean``."""
        missing = [lag for lag, c in zip(self.lags, self.count, strict=True) if c == 0]
        if missing:
            raise ValueError(
                f"{owner}: no pairs of samples at lags {missing}: every episode and chunk "
                "is shorter than the lag"
            )
        c = torch.tensor(self.count, dtype=torch.float64, device=self.cross.device)
        m = mean - self.shift
        later, earlier = self.later / c[:, None], self.earlier / c[:, None]
        cov = self.cross / c[:, None, None] - m[:, None] * earlier[:, None, :]
        cov = cov - later[:, :, None] * m + torch.outer(m, m)
        return symmetric_part(cov)


def joint_diagonalizer(mats: Tensor, *, sweeps: int = 100, tol: float = 1e-12) -> Tensor:
    """The rotation V (K, K) that makes V^T M V as diagonal as it can for every symmetric M
    of mats (M, K, K) together: Jacobi rotations of pairs (p, q), each by the closed-form
    angle that maximizes the sum of the squared diagonals (Cardoso & Souloumiac 1996), in
    sweeps until no rotation's sine exceeds ``tol``. The sweeps run in float64 numpy on the
    CPU: the matrices are small, and a rotation is a few vector operations."""
    m = mats.detach().to("cpu", torch.float64).numpy().copy()
    k = m.shape[-1]
    v = np.eye(k)
    for _ in range(sweeps):
        largest = 0.0
        for p in range(k - 1):
            for q in range(p + 1, k):
                d = m[:, p, p] - m[:, q, q]
                o = m[:, p, q] + m[:, q, p]
                theta = 0.25 * math.atan2(2 * float(d @ o), float(d @ d - o @ o))
                c, s = math.cos(theta), math.sin(theta)
                if abs(s) <= tol:
                    continue
                largest = max(largest, abs(s))
                for a in (m, m.swapaxes(1, 2), v):  # columns, rows (a view), the rotation
                    _rotate(a, p, q, c, s)
        if largest <= tol:
            break
    return torch.from_numpy(v).to(mats.device)


def _rotate(a: np.ndarray, p: int, q: int, c: float, s: float) -> None:
    """Columns p and q (last axis) of a become c a_p + s a_q and c a_q - s a_p, in place."""
    ap = a[..., p].copy()
    a[..., p] = c * ap + s * a[..., q]
    a[..., q] = c * a[..., q] - s * ap


def tie_break(directions: Tensor, dcov: Tensor, lagged: Tensor) -> tuple[Tensor, Tensor]:
    """SFA's kept directions (D, K) rotated among themselves to diagonalize jointly the
    outputs' difference covariance (from ``dcov``, (D, D)) and their lagged covariances
    (from ``lagged``, (L, D, D)); returns (directions, delta) sorted by delta ascending,
    where delta[j] is output j's mean squared one-step difference. The rotated deltas stay
    within the range of the deltas before, so a caller that rotates only the slowest few
    directions keeps the order."""
    out_d = symmetric_part(directions.T @ dcov @ directions)
    out_lagged = directions.T @ lagged @ directions
    # -dcov/2 is the one-step lagged covariance up to the identity: the same scale as the rest
    v = joint_diagonalizer(torch.cat(((-0.5 * out_d)[None], out_lagged)))
    delta = (v * (out_d @ v)).sum(0)
    order = torch.argsort(delta)
    return (directions @ v)[:, order], delta[order]
