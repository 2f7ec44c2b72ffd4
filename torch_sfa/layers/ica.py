"""FastICA (Hyvarinen 1999): symmetric fixed-point iteration on whitened input."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..seeding import seeded_generator
from .arguments import check_choice, check_int, check_positive, check_seed
from .base import FitLayer, FitStats, ProjectionLayer
from .linalg import Moments, fix_signs, output_count, whitener

#: contrast names (sklearn's and MDP's spellings) -> the nonlinearity they use
FUNS = {"logcosh": "tanh", "tanh": "tanh", "pow3": "pow3", "cube": "pow3"}


@dataclass
class ICAStats(FitStats):
    """FastICA's fit-time data: the moments, and the chunks for the later passes."""

    moments: Moments
    chunks: list[Tensor] = field(default_factory=list)  # (M, D) float64 each


class FastICA(ProjectionLayer):
    """Independent components by symmetric FastICA with a tanh ('logcosh') or pow3 ('cube')
    contrast; the PCA+ICA baseline of the thesis.

    FastICA needs several passes over its data, so `partial_fit` keeps the chunks (place
    it after a PCA/Whitening reduction); `finalize` whitens them (ddof=0) to
    ``out_features`` dims and iterates from a random orthogonal start drawn with ``seed``
    until ``max |1 - |diag(W_new W^T)|| < tol`` or ``max_iter``; it warns if it did not
    converge (``converged`` / ``n_iter`` tell). Outputs have unit variance; sign: each
    column's largest-magnitude projection coefficient is positive. ``seed=None`` draws the
    start from fresh entropy (not reproducible).

    Args:
        out_features: K, the number of independent components; None keeps every usable
            direction.
        fun: the contrast: ``"logcosh"`` or ``"tanh"`` (the same), ``"pow3"`` or
            ``"cube"`` (the same).
        max_iter: the most fixed-point iterations.
        tol: the convergence tolerance on the change of the unmixing matrix.
        seed: seed of the random orthogonal start.
        clip: make ``out_features`` an upper bound instead of an error.
        rank_tol: relative eigenvalue threshold of the whitening.

    Shapes:
        input ``(..., D)``; output ``(..., K)``. Buffers: ``mean`` (D,), ``projection``
        (D, K), ``n_iter`` ().

    Warns:
        RuntimeWarning: when ``max_iter`` iterations did not converge.
    """

    _stats: ICAStats | None

    def __init__(
        self,
        out_features: int | None = None,
        *,
        fun: str = "logcosh",
        max_iter: int = 200,
        tol: float = 1e-4,
        seed: int | None = None,
        clip: bool = False,
        rank_tol: float = 1e-10,
    ) -> None:
        super().__init__(out_features, clip=clip, rank_tol=rank_tol)
        name = type(self).__name__
        self.fun = check_choice(name, "fun", fun, tuple(FUNS))
        self.max_iter = check_int(name, "max_iter", max_iter)
        self.tol = check_positive(name, "tol", tol)
        self.seed = check_seed(name, "seed", seed)
        self.register_buffer("n_iter", torch.zeros((), dtype=torch.long))
        self.register_buffer("converged", torch.zeros((), dtype=torch.bool))

    def _start_stats(self, x: Tensor) -> ICAStats:
        return ICAStats(x.shape[-1], Moments.around(x.reshape(-1, x.shape[-1])))

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        x2 = x.reshape(-1, x.shape[-1])
        mom = self._stats.moments
        mom.add(mom.shifted(x2))
        self._stats.chunks.append(x2.to(torch.float64))

    def _solve(self) -> None:
        name = type(self).__name__
        mean, cov = self._stats.moments.mean_cov()
        vecs, vals, deficit = whitener(cov, self.rank_tol, name)
        k = output_count(name, self.out_features, vals.numel(), deficit, cov.shape[0], self.clip)
        white = vecs[:, :k] * vals[:k].rsqrt()
        z = torch.cat(self._stats.chunks).sub_(mean) @ white
        w, n_iter, converged = _symmetric_fastica(
            z, FUNS[self.fun], self.max_iter, self.tol, self.seed
        )
        if not converged:
            warnings.warn(
                f"{name}: did not converge in {self.max_iter} iterations (tol={self.tol}); "
                "raise max_iter or tol",
                RuntimeWarning,
                stacklevel=4,
            )
        self.mean = mean
        self.projection = fix_signs(white @ w.T)
        self.n_iter = torch.tensor(n_iter, device=mean.device)
        self.converged = torch.tensor(converged, device=mean.device)

    def extra_repr(self) -> str:
        return f"out_features={self.out_features}, fun={self.fun!r}, {FitLayer.extra_repr(self)}"


def _sym_decorrelate(w: Tensor) -> Tensor:
    """W <- (W W^T)^(-1/2) W."""
    vals, vecs = torch.linalg.eigh(w @ w.T)
    return (vecs * vals.clamp_min(1e-300).rsqrt()) @ vecs.T @ w


def _symmetric_fastica(
    z: Tensor, fun: str, max_iter: int, tol: float, seed: int | None
) -> tuple[Tensor, int, bool]:
    """Fixed point W <- E[g(Wz) z^T] - diag(E[g'(Wz)]) W, then symmetric decorrelation."""
    k = z.shape[1]
    gen = seeded_generator(seed, "cpu")  # drawn on the CPU: the same start on every device
    w = torch.randn(k, k, generator=gen, dtype=torch.float64).to(z.device)
    w = _sym_decorrelate(w)
    n = z.shape[0]
    for it in range(1, max_iter + 1):
        u = z @ w.T
        if fun == "tanh":
            g = torch.tanh(u)
            gp = (1 - g * g).mean(0)
        else:
            g = u * u * u
            gp = 3 * (u * u).mean(0)
        w_new = _sym_decorrelate(g.T @ z / n - gp[:, None] * w)
        lim = ((w_new * w).sum(1).abs() - 1).abs().max()
        w = w_new
        if lim < tol:
            return w, it, True
    return w, max_iter, False
