"""Whitening (PCA sphering) and PCA projection: the thesis' PCA baseline (section 4.4)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .base import FitStats, ProjectionLayer
from .linalg import Moments, fix_signs, output_count, whitener


@dataclass
class CovarianceStats(FitStats):
    """The fit-time sums of Whitening and PCA: the samples' moments."""

    moments: Moments


class _CovarianceLayer(ProjectionLayer):
    """Shared fitting of the mean and covariance (ddof=0, float64, shifted).

    ``out_features`` above the usable rank is an error unless ``clip=True``.
    """

    _fitted = ("mean", "projection", "explained_variance")
    _stats: CovarianceStats | None

    def __init__(
        self,
        out_features: int | None = None,
        *,
        clip: bool = False,
        rank_tol: float = 1e-10,
        matmul_dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__(out_features, clip=clip, rank_tol=rank_tol)
        self._use_products(matmul_dtype)

    def _start_stats(self, x: Tensor) -> CovarianceStats:
        moments = Moments.around(x.reshape(-1, x.shape[-1]), self.matmul_dtype)
        return CovarianceStats(x.shape[-1], moments)

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        mom = self._stats.moments
        mom.add(mom.shifted(x.reshape(-1, x.shape[-1])))

    def _solve(self) -> None:
        name = type(self).__name__
        mean, cov = self._stats.moments.mean_cov()
        vecs, vals, deficit = whitener(cov, self.solve_tol, name)
        k = output_count(name, self.out_features, vals.numel(), deficit, cov.shape[0], self.clip)
        self.mean = mean
        self.explained_variance = vals[:k]
        self.projection = self._projection(fix_signs(vecs[:, :k]), vals[:k])
        self.rank_deficit = torch.tensor(deficit, device=mean.device)

    def _projection(self, vecs: Tensor, vals: Tensor) -> Tensor:
        raise NotImplementedError


class Whitening(_CovarianceLayer):
    """PCA sphering: outputs are the leading principal components scaled to unit variance.

    Components are ordered by decreasing variance (``explained_variance``). The rank is
    decided on the correlation matrix (directions with eigenvalue <= ``rank_tol`` * its
    largest are dropped; see `whitener`), so it does not depend on the units of any input
    column; constant columns get exact zero coefficients. Sign: each column's
    largest-magnitude eigenvector coefficient is positive.

    Args:
        out_features: K, the number of components kept; None keeps every usable one.
        clip: make ``out_features`` an upper bound instead of an error.
        rank_tol: relative eigenvalue threshold on the correlation matrix.
        matmul_dtype: dtype of the per-chunk products (float64 or float32).

    Shapes:
        input ``(..., D)`` (any number of samples: no time axis needed); output
        ``(..., K)``, zero mean and identity covariance (ddof=0) on the fitting data.
        Buffers: ``mean`` (D,), ``projection`` (D, K), ``explained_variance`` (K,)
        descending, ``rank_deficit`` ().
    """

    def _projection(self, vecs: Tensor, vals: Tensor) -> Tensor:
        return vecs * vals.rsqrt()


class PCA(_CovarianceLayer):
    """Projection on the leading principal components, variance kept (not scaled).

    ``explained_variance`` (K,) is descending; ``projection`` has orthonormal columns,
    each with its largest-magnitude coefficient positive. Takes the arguments of
    `Whitening`; output ``(..., K)`` with zero mean and variances ``explained_variance``.
    """

    def _projection(self, vecs: Tensor, vals: Tensor) -> Tensor:
        return vecs
