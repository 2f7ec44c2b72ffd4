"""Float64 statistics and linear algebra shared by the projection layers.

`Moments` accumulates count, sum and scatter; `Sphere` (SFA), `whitener` (PCA),
`output_count` and `fix_signs` turn a covariance into kept directions with a deterministic
sign, deciding the rank on the correlation matrix (independent of the columns' units);
`Projector` applies a fitted ``(x - mean) @ projection`` fast in the input's dtype.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class Moments:
    """Float64 count, sum and scatter of shifted samples (shift: the first chunk's mean).

    `matmul_dtype` is the dtype of the chunk product X^T X; float64 is exact to rounding,
    float32 is ~2x faster on CPU (the sum over chunks is still float64).
    """

    shift: Tensor  # (D,)
    sum: Tensor  # (D,) sum of shifted samples
    scatter: Tensor  # (D, D) sum of outer products of shifted samples
    matmul_dtype: torch.dtype = torch.float64
    n: int = 0

    @classmethod
    def around(cls, x2: Tensor, matmul_dtype: torch.dtype = torch.float64) -> Moments:
        """Empty moments shifted by the mean of x2 (M, D), the first chunk's samples."""
        total = column_sum(x2) if matmul_dtype != torch.float64 else x2.sum(0, dtype=torch.float64)
        shift = total / x2.shape[0]
        d = x2.shape[1]
        scatter = torch.zeros(d, d, dtype=torch.float64, device=x2.device)
        return cls(shift, torch.zeros_like(shift), scatter, matmul_dtype)

    def shifted(self, x2: Tensor) -> Tensor:
        """x2 (M, D) minus the shift, in matmul_dtype."""
        shift = self.shift.to(self.matmul_dtype)
        if x2.dtype != self.matmul_dtype:
            return x2.to(self.matmul_dtype).sub_(shift)  # one copy, not two
        return x2 - shift

    def add(self, xs: Tensor) -> None:
        """Add already shifted samples xs (M, D) (the scatter's upper triangle, see `gram`)."""
        self.n += xs.shape[0]
        self.sum += column_sum(xs)
        add_gram(self.scatter, xs)

    def mean_cov(self) -> tuple[Tensor, Tensor]:
        """(mean, covariance with ddof=0), float64."""
        m = self.sum / self.n
        cov = symmetric(self.scatter).div_(self.n).sub_(torch.outer(m, m))  # exactly symmetric
        return self.shift + m, cov


def column_sum(xs: Tensor) -> Tensor:
    """The float64 column sums of xs (M, D). A float32 xs (float32 products) is summed in
    float32 and only the (D,) result converted: as accurate as its products, and without a
    float64 copy of xs (which took most of the accumulation time on image data)."""
    if xs.dtype == torch.float64:
        return xs.sum(0)
    return xs.sum(0).to(torch.float64)


#: column strips of `add_gram`: wide enough for full-speed matrix products
_STRIP = 256


def add_gram(acc: Tensor, x: Tensor) -> None:
    """acc (D, D) float64 += the upper triangle (with the diagonal) of x^T x, x (M, D).

    Computed as strips x[:, i:i+s]^T x[:, i:], i.e. about half the flops of x.T @ x for a
    wide x; the strict lower triangle of acc is left as it was. `symmetric` completes it.
    """
    d = x.shape[1]
    if d <= 2 * _STRIP:
        acc += (x.T @ x).to(acc.dtype)
        return
    for i in range(0, d, _STRIP):
        acc[i : i + _STRIP, i:] += (x[:, i : i + _STRIP].T @ x[:, i:]).to(acc.dtype)


def symmetric(upper: Tensor) -> Tensor:
    """The symmetric matrix whose upper triangle (with the diagonal) is upper's."""
    return torch.triu(upper) + torch.triu(upper, 1).T


def _correlation(cov: Tensor, name: str) -> tuple[Tensor, Tensor, Tensor]:
    """(live, scale, corr): the columns with non-zero variance, their 1/std and their
    correlation matrix. Constant columns (exact zero variance: the shifted samples are exact
    zeros) are left out, so their coefficients stay exact zeros."""
    var = cov.diagonal()
    live = (var > 0).nonzero().squeeze(1)
    if live.numel() == 0 or not bool(torch.isfinite(var).all()):
        raise ValueError(f"{name}: the input is constant (zero covariance); nothing to fit")
    scale = var[live].rsqrt()
    return live, scale, _scaled(cov, live, scale)


def _scaled(a: Tensor, live: Tensor, scale: Tensor) -> Tensor:
    """diag(scale) a[live][:, live] diag(scale), without the gathers when all are live."""
    sub = a if live.numel() == a.shape[0] else a[live][:, live]
    return (sub * scale).mul_(scale[:, None])


def _kept(evals: Tensor, rank_tol: float) -> Tensor:
    """Which ascending eigenvalues of a correlation matrix are above rank_tol * largest."""
    return evals > rank_tol * evals[-1]


def whitener(cov: Tensor, rank_tol: float, name: str) -> tuple[Tensor, Tensor, int]:
    """Eigen-decompose cov; return (eigvecs, eigvals) of the kept directions, descending,
    and the number of dropped directions.

    The rank is decided on the correlation matrix, so rescaling one input column (changing
    its units) never changes it; the kept directions are the leading eigenvectors of cov
    itself (principal axes in the input's units), less any whose eigenvalue rounds to <= 0
    (variances more than ~1e12 apart: use SFA's `Sphere` there). Constant columns get
    exact zero rows."""
    live, _, corr = _correlation(cov, name)
    rank = int(_kept(torch.linalg.eigvalsh(corr), rank_tol).sum())
    evals, evecs = torch.linalg.eigh(cov[live][:, live])
    keep = torch.zeros_like(evals, dtype=torch.bool)
    keep[evals.numel() - rank :] = True
    keep &= evals > 0
    vals = evals[keep].flip(0)
    vecs = cov.new_zeros(cov.shape[0], vals.numel())
    vecs[live] = evecs[:, keep].flip(1)
    return vecs, vals, int(cov.shape[0] - vals.numel())


@dataclass
class Sphere:
    """A whitening W (D, r) of a covariance, W^T cov W = I over its kept directions, built
    in the standardized basis cov = S^-1 R S^-1 (S = diag(1/std) over the ``live``,
    non-constant columns; constant columns get exact zero rows of W), so the rank decision
    and the conditioning are independent of each column's scale.

    When R is provably of full rank under ``rank_tol`` (`_full_rank_cholesky`), W = S L^-T
    from R = L L^T and W is applied by triangular solves (~10x cheaper than an
    eigendecomposition); otherwise W = S V Lambda^-1/2 over the eigenvalues of R above
    ``rank_tol`` * largest (``basis`` = V Lambda^-1/2).
    """

    width: int  # D
    live: Tensor  # (D',) indices of the non-constant columns
    scale: Tensor  # (D',) 1/std of those columns
    chol: Tensor | None  # (D', D') lower Cholesky factor of R (full-rank path)
    basis: Tensor | None  # (D', r) V Lambda^-1/2 (eigh path)

    @classmethod
    def of(cls, cov: Tensor, rank_tol: float, name: str) -> Sphere:
        live, scale, corr = _correlation(cov, name)
        chol = _full_rank_cholesky(corr, rank_tol)
        if chol is not None:
            return cls(cov.shape[0], live, scale, chol, None)
        evals, evecs = torch.linalg.eigh(corr)
        keep = _kept(evals, rank_tol)
        return cls(cov.shape[0], live, scale, None, evecs[:, keep] * evals[keep].rsqrt())

    @property
    def rank(self) -> int:
        return int((self.chol if self.chol is not None else self.basis).shape[1])

    @property
    def deficit(self) -> int:
        return self.width - self.rank

    def reduce(self, a: Tensor) -> Tensor:
        """W^T a W (r, r) for a symmetric (D, D) a."""
        a_s = _scaled(a, self.live, self.scale)
        if self.chol is not None:
            x = torch.linalg.solve_triangular(self.chol, a_s, upper=False)  # L^-1 a_s
            m = torch.linalg.solve_triangular(self.chol, x.T, upper=False)  # L^-1 a_s L^-T
        else:
            m = self.basis.T @ a_s @ self.basis
        return (m + m.T) * 0.5

    def expand(self, v: Tensor) -> Tensor:
        """W v (D, k) for v (r, k)."""
        if self.chol is not None:
            sub = torch.linalg.solve_triangular(self.chol.T, v, upper=True)  # L^-T v
        else:
            sub = self.basis @ v
        out = v.new_zeros(self.width, v.shape[1])
        out[self.live] = sub * self.scale[:, None]
        return out


def _full_rank_cholesky(corr: Tensor, rank_tol: float) -> Tensor | None:
    """L for corr = L L^T when every eigenvalue of corr is provably above rank_tol times
    the largest, else None (the eigh path then decides the rank).

    The proof is cheap: lambda_min >= 1 / trace(corr^-1) = 1 / ||L^-1||_F^2 and
    lambda_max <= ||corr||_F, so the test never keeps a direction the eigenvalue rule
    would drop (it may send a barely full-rank matrix to the eigh path)."""
    chol, info = torch.linalg.cholesky_ex(corr)
    if int(info) != 0:
        return None
    eye = torch.eye(corr.shape[0], dtype=corr.dtype, device=corr.device)
    linv = torch.linalg.solve_triangular(chol, eye, upper=False)
    lower = 1.0 / float(linv.square().sum())
    if not lower > rank_tol * float(torch.linalg.matrix_norm(corr)):
        return None
    return chol


#: `slowest` uses subspace iteration from this size on (smaller: a full eigh is cheap)
_SUBSPACE_FROM = 1000


def slowest(m: Tensor, k: int, *, iters: int = 40, tol: float = 1e-12) -> tuple[Tensor, Tensor]:
    """The k smallest eigenpairs (ascending values (k,), vectors (D, k)) of a symmetric
    positive definite m, e.g. SFA's whitened difference covariance.

    From ``_SUBSPACE_FROM`` on: inverse subspace iteration on a block of 2k + 32 vectors
    with the Cholesky factor of m and a Rayleigh-Ritz step per iteration, stopped when every
    wanted residual ||m v - theta v|| is <= ``tol`` * ||m||_F; that is ~3 D^2 (2k + 32)
    flops per iteration instead of an O(D^3) full eigendecomposition. Falls back to
    torch.linalg.eigh when m is small, not positive definite or the iteration has not
    converged after ``iters`` steps, so the result is always as accurate as eigh's.
    """
    d = m.shape[0]
    p = min(d, 2 * k + 32)
    if d < _SUBSPACE_FROM or 3 * p > d:
        vals, vecs = torch.linalg.eigh(m)
        return vals[:k], vecs[:, :k]
    chol, info = torch.linalg.cholesky_ex(m)
    if int(info) == 0:
        g = torch.Generator(device=m.device).manual_seed(0)
        q = torch.linalg.qr(torch.randn(d, p, generator=g, dtype=m.dtype, device=m.device))[0]
        bound = tol * float(torch.linalg.matrix_norm(m))
        for _ in range(iters):
            z = torch.linalg.solve_triangular(chol, q, upper=False)  # 2x cholesky_solve's speed
            q = torch.linalg.qr(torch.linalg.solve_triangular(chol.T, z, upper=True))[0]
            mq = m @ q
            theta, s = torch.linalg.eigh((q.T @ mq + mq.T @ q) * 0.5)
            q, mq = q @ s, mq @ s
            resid = (mq[:, :k] - q[:, :k] * theta[:k]).norm(dim=0)
            if float(resid.max()) <= bound:
                return theta[:k], q[:, :k]
    vals, vecs = torch.linalg.eigh(m)
    return vals[:k], vecs[:, :k]


def output_count(
    name: str, out_features: int | None, rank: int, deficit: int, width: int, clip: bool
) -> int:
    """How many outputs to keep: out_features, all usable directions when None, and at most
    the usable rank when ``clip`` (otherwise asking for more is a clear error)."""
    if out_features is None:
        return rank
    if out_features <= rank:
        return out_features
    if clip:
        return rank
    raise ValueError(
        f"{name}: out_features={out_features} exceeds the usable rank {rank} of the input "
        f"({deficit} of {width} directions are (near) constant); add torch_sfa.Noise "
        f"before it, ask for fewer features, or pass clip=True to keep at most {rank}"
    )


def fix_signs(projection: Tensor) -> Tensor:
    """Flip columns so each column's largest-magnitude coefficient is positive
    (projection (..., D, K): per matrix of a batch)."""
    idx = projection.abs().argmax(-2, keepdim=True)
    sign = torch.sign(projection.gather(-2, idx))
    sign[sign == 0] = 1
    return projection * sign


class Projector:
    """(x - mean) @ projection in one dtype, folding the mean into a bias when safe."""

    def __init__(self, mean: Tensor, projection: Tensor, dtype: torch.dtype) -> None:
        self.mean_src, self.src = mean, projection  # the buffers this was made from
        self.p = projection.to(dtype)
        self.p_t = self.p.T.contiguous()
        self.fold = dtype == torch.float64 or fold_is_safe(mean, projection)
        self.bias = -(mean.to(projection.dtype) @ projection).to(dtype)
        self.bias_col = self.bias[:, None]
        self.mean = mean.to(dtype)

    def __call__(self, x: Tensor, rows: bool = False) -> Tensor:
        """The projection of x (..., D); ``rows=True`` asks for a row-major result also from
        feature-major input (cheaper for a consumer that regroups rows, e.g. JoinFields)."""
        lead = x.shape[:-1]
        x2 = x.reshape(-1, x.shape[-1])
        if not self.fold:
            y = (x2 - self.mean) @ self.p
        elif x2.shape[0] > 1 and x2.stride(0) == 1 and not rows:
            # feature-major input (e.g. from PolynomialExpansion): stay feature-major
            y = torch.addmm(self.bias_col, self.p_t, x2.T).T
        else:
            y = torch.addmm(self.bias, x2, self.p)
        return y.reshape(*lead, self.p.shape[1])


def folded_bias(mean: Tensor, projection: Tensor, dtype: torch.dtype) -> Tensor:
    """``-mean @ projection`` in ``dtype``: the bias that ``x @ projection`` needs to give
    ``(x - mean) @ projection`` ((K,), or (P, K) for per-field means (P, D))."""
    return -(mean.to(dtype) @ projection.to(dtype))


def fold_is_safe(mean: Tensor, projection: Tensor) -> bool:
    """Whether ``x @ P - mean @ P`` keeps float32 precision (``|mean| @ |P|`` not >> 1)."""
    # x @ P - mean @ P loses float32 precision when |mean| @ |P| >> 1 (e.g. pixels 0..255).
    return bool((mean.abs().to(projection.dtype) @ projection.abs()).max() < 100.0)
