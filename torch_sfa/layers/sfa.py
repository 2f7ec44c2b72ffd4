"""Linear Slow Feature Analysis (Wiskott & Sejnowski 2002) as a fit/forward layer."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from .arguments import check_lag_outputs, check_lags
from .base import FitStats, ProjectionLayer
from .lags import LaggedMoments, tie_break
from .linalg import (
    FLOAT32_PRODUCT_PENCIL_TOL,
    PENCIL_TOL,
    Moments,
    Sphere,
    add_gram,
    fix_signs,
    output_count,
    symmetric,
)

#: time steps are processed in blocks of about this many elements (float64 copies)
_BLOCK_ELEMENTS = 1 << 23
#: above this many sequences per chunk, blocks hold whole sequences instead of time slices
_MANY_SEQUENCES = 1024


@dataclass
class SFAStats(FitStats):
    """SFA's fit-time sums: moments of the samples, scatter of their forward differences."""

    moments: Moments
    dscatter: Tensor  # (D, D) float64 sum of dx dx^T over the kept differences (upper triangle)
    nd: int = 0  # number of kept differences
    lagged: LaggedMoments | None = None  # pairs at the tie-breaking lags (`SFA.lags`)


def require_differences(name: str, nd: float) -> None:
    """Refuse a solve with no time differences (every step an episode start)."""
    if nd == 0:
        raise ValueError(
            f"{name}: no time differences to fit: every step is an episode start "
            "or a sequence boundary"
        )


class SFA(ProjectionLayer):
    """Linear SFA: the projections of the input that vary slowest in time.

    Fitting accumulates, in float64 on the data's device, the count, sum and scatter of
    the samples (shifted by the first chunk's mean) and the second moment of the forward
    differences ``x[t] - x[t-1]``. A difference never crosses a chunk, a sequence (leading
    dims of a (B, T, D) chunk) or an episode start (``episode_starts[..., t]`` True drops
    ``x[t] - x[t-1]``).

    The solve whitens the covariance (ddof=0, i.e. the temporal average <.> of the
    thesis) in the standardized basis (`Sphere`): constant columns are left out (their
    coefficients are exact zeros) and directions whose eigenvalue of the correlation matrix
    is <= ``rank_tol`` * its largest are dropped, so the rank does not depend on the units
    of any input column (the count is ``rank_deficit``). It then takes the eigenvectors
    of the whitened difference covariance, ascending (only the kept ones: `slowest`). On
    the fitting data the outputs have zero mean, unit variance (ddof=0) and are
    decorrelated; ``delta[j]`` is the mean squared forward difference of output j,
    ascending (slowest first).

    ``lags`` breaks ties: SFA's solution is unique only up to rotations among equally slow
    outputs (e.g. two directions of a ball that flip equally often). With lags, fitting also
    sums the pairs (x[t], x[t-l]) of each lag l (within a chunk and an episode, as the
    differences), and the kept outputs are rotated among themselves to diagonalize jointly
    their difference covariance and their covariances at those lags (`torch_sfa.layers.lags`:
    TDSEP's criterion in the slow subspace, as Blaschke, Zito & Wiskott's independent SFA).
    The outputs stay white and span the same subspace; ``delta`` is then each rotated
    output's mean squared difference, sorted ascending. ``lag_outputs`` limits the rotation
    to that many slowest outputs (the ones a policy reads, say), leaving the rest as SFA
    gives them.

    ``out_features`` larger than the usable rank is an error, unless ``clip=True`` makes it
    an upper bound (the thesis stack asks 32 features of a 25-pixel 5x5 image).

    Sign convention: in each column of ``projection`` the coefficient of largest
    magnitude is positive (deterministic and independent of chunking and data order).

    ``matmul_dtype`` is the dtype of the chunk products X^T X and dX^T dX (their sums over
    chunks are float64): float32 roughly halves the fit time of image data and matched the
    float64 fit with |corr| >= 0.9999998 per feature on Pong 10x10 (tests/layers/
    test_fast_fit.py).

    Buffers: ``mean`` (D,), ``projection`` (D, K), ``delta`` (K,), ``rank_deficit`` ().
    Forward is ``(x - mean) @ projection`` in the input's dtype, over any leading dims.

    Args:
        out_features: K, the number of slow features kept (slowest first); None keeps every
            usable direction.
        clip: make ``out_features`` an upper bound instead of an error when the usable rank
            of the input is smaller.
        rank_tol: directions whose eigenvalue of the input's correlation matrix is at most
            ``rank_tol`` times the largest are dropped (raised to 1e-6 with float32
            products, see `solve_tol`).
        matmul_dtype: dtype of the per-chunk products, ``torch.float64`` or
            ``torch.float32``; their sums are float64 either way.
        lags: time lags (distinct ints >= 2) whose covariances choose the basis of the
            kept outputs (above); empty: SFA's own basis.
        lag_outputs: rotate only this many slowest outputs by the lags; None: all kept.
            Needs ``lags``.

    Shapes:
        input ``(..., T, D)`` to fit (T >= 2 per chunk) and ``(..., D)`` to forward;
        output ``(..., K)``.

    Raises:
        torch_sfa.errors.ArgumentError: a bad constructor argument (a ValueError).
        ValueError: at ``finalize``: ``out_features`` above the usable rank (without
            ``clip``), or no time differences at all (every step an episode start).
        NotFittedError: forward before the layer is fitted.

    Examples:
        ```python
        import torch
        import torch_sfa

        t = torch.linspace(0, 20, 2000, dtype=torch.float64)[:, None]
        x = torch.cat([torch.sin(t) + torch.sin(30 * t), torch.sin(30 * t)], -1)  # (T, 2)
        sfa = torch_sfa.SFA(1).fit(x)  # closed form; returns the layer
        y = sfa(x)  # (T, 1): sin(t), up to scale, with unit variance
        assert abs(torch.corrcoef(torch.cat([y, torch.sin(t)], -1).T)[0, 1]) > 0.99
        ```
    """

    _fitted = ("mean", "projection", "delta")
    _min_time = 2
    _stats: SFAStats | None

    def __init__(
        self,
        out_features: int | None = None,
        *,
        clip: bool = False,
        rank_tol: float = 1e-10,
        matmul_dtype: torch.dtype = torch.float64,
        lags: Sequence[int] = (),
        lag_outputs: int | None = None,
    ) -> None:
        super().__init__(out_features, clip=clip, rank_tol=rank_tol)
        self._use_products(matmul_dtype)
        self.lags = check_lags(type(self).__name__, lags)
        self.lag_outputs = check_lag_outputs(type(self).__name__, lag_outputs, self.lags)

    @property
    def pencil_tol(self) -> float:
        """The residual at which the iterative solve of a large input stops
        (`linalg.pencil_slowest`): float64 rounding, or with float32 products the level of
        their own rounding."""
        if self.matmul_dtype == torch.float32:
            return FLOAT32_PRODUCT_PENCIL_TOL
        return PENCIL_TOL

    def _start_stats(self, x: Tensor) -> SFAStats:
        n, t, d = x.shape
        dscatter = torch.zeros(d, d, dtype=torch.float64, device=x.device)
        moments = Moments.around(x.reshape(n * t, d), self.matmul_dtype)
        lagged = LaggedMoments.empty(self.lags, moments.shift) if self.lags else None
        return SFAStats(d, moments, dscatter, lagged=lagged)

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        n, t, d = x.shape
        if n > _MANY_SEQUENCES:
            # e.g. receptive fields: whole sequences per block (contiguous, no overlaps)
            rows = max(1, _BLOCK_ELEMENTS // max(1, t * d))
            for i in range(0, n, rows):
                s = None if starts is None else starts[i : i + rows]
                self._accumulate_in_time(x[i : i + rows], s)
        else:
            self._accumulate_in_time(x, starts)

    def _accumulate_in_time(self, x: Tensor, starts: Tensor | None) -> None:
        n, t, d = x.shape
        step = max(2, _BLOCK_ELEMENTS // max(1, n * d))  # bound the float64 copies
        for a in range(0, t, step):
            a0 = max(a - 1, 0)  # one step of overlap for the difference at a
            b = min(a + step, t)
            self._accumulate_block(
                x[:, a0:b], None if starts is None else starts[:, a0:b], skip_first=a0 < a
            )
        if self._stats.lagged is not None:
            self._accumulate_lags(x, starts)

    def _accumulate_lags(self, x: Tensor, starts: Tensor | None) -> None:
        """The tie-breaking lags' pairs, in time blocks overlapping by the largest lag."""
        lagged, mom = self._stats.lagged, self._stats.moments
        n, t, d = x.shape
        overlap = lagged.lags[-1]
        step = max(overlap + 1, _BLOCK_ELEMENTS // max(1, n * d))
        for a in range(0, t, step):
            a0, b = max(a - overlap, 0), min(a + step, t)
            xs = mom.shifted(x[:, a0:b].reshape(-1, d)).view(n, b - a0, d)
            lagged.add(xs, None if starts is None else starts[:, a0:b], first=a - a0)

    def _accumulate_block(self, x: Tensor, starts: Tensor | None, skip_first: bool) -> None:
        st = self._stats
        mom = st.moments
        n, t, d = x.shape
        xs = mom.shifted(x.reshape(n * t, d)).view(n, t, d)
        mom.add((xs[:, 1:] if skip_first else xs).reshape(-1, d))
        if t < 2:
            return
        dx = xs[:, 1:] - xs[:, :-1]
        if starts is not None and bool(starts[:, 1:].any()):
            dx = dx[~starts[:, 1:]]
        else:
            dx = dx.reshape(-1, d)
        st.nd += dx.shape[0]
        add_gram(st.dscatter, dx)

    def extra_repr(self) -> str:
        lags = f", lags={self.lags}" if self.lags else ""
        among = f", lag_outputs={self.lag_outputs}" if self.lag_outputs is not None else ""
        return super().extra_repr() + lags + among

    def _solve(self) -> None:
        self._solve_from(*self._moments())

    def _moments(self, st: SFAStats | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """(mean, covariance, difference covariance) of ``st`` (default: the accumulated
        statistics)."""
        st = self._stats if st is None else st
        require_differences(type(self).__name__, st.nd)
        mean, cov = st.moments.mean_cov()
        return mean, cov, symmetric(st.dscatter) / st.nd

    def _solve_from(self, mean: Tensor, cov: Tensor, dcov: Tensor) -> None:
        """Set the buffers from the input mean (D,) or (P, D), its covariance (D, D) and the
        difference covariance (D, D): whiten, then the slowest kept directions."""
        name = type(self).__name__
        sphere = Sphere.of(cov, self.solve_tol, name)
        deficit = sphere.deficit
        k = output_count(name, self.out_features, sphere.rank, deficit, cov.shape[0], self.clip)
        dvals, directions = sphere.slowest(dcov, k, self.pencil_tol)
        lagged = getattr(self._stats, "lagged", None)
        if lagged is not None:  # rotate the lag_outputs slowest (all by default); keep the rest
            covs = lagged.covariances(mean, name)
            m = k if self.lag_outputs is None else min(self.lag_outputs, k)
            head, head_vals = tie_break(directions[:, :m], dcov, covs)
            directions = torch.cat((head, directions[:, m:]), 1)
            dvals = torch.cat((head_vals, dvals[m:]))
        self.mean = mean
        self.projection = fix_signs(directions)
        self.delta = dvals.clamp_min(0)
        self.rank_deficit = torch.tensor(deficit, device=mean.device)
