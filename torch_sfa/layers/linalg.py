"""Float64 statistics and linear algebra shared by the projection layers.

`Moments` accumulates count, sum and scatter; `Sphere` (SFA), `whitener` (PCA),
`output_count` and `fix_signs` turn a covariance into kept directions with a deterministic
sign, deciding the rank on the correlation matrix (independent of the columns' units);
`Projector` applies a fitted ``(x - mean) @ projection`` fast in the input's dtype.
"""

from __future__ import annotations

import math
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


#: `pencil_slowest`'s residual tolerance (whitened units): float64 rounding of the vectors
PENCIL_TOL = 1e-9
#: the same with float32 chunk products, whose rounding moves the directions by more
FLOAT32_PRODUCT_PENCIL_TOL = 1e-5


@dataclass
class Sphere:
    """A whitening W (D, r) of a covariance, W^T cov W = I over its kept directions, built
    in the standardized basis cov = S^-1 R S^-1 (S = diag(1/std) over the ``live``,
    non-constant columns; constant columns get exact zero rows of W), so the rank decision
    and the conditioning are independent of each column's scale.

    When R is provably of full rank under ``rank_tol`` (`_full_rank_floor`: a proven lower
    bound ``floor`` on its smallest eigenvalue), nothing is decomposed up front: `slowest`
    then solves the pencil (a, R) directly (`pencil_slowest`) for a large R, or whitens by
    the Cholesky factor R = L L^T, W = S L^-T, applied by triangular solves. Otherwise
    W = S V Lambda^-1/2 over the eigenvalues of R above ``rank_tol`` * largest (``basis`` =
    V Lambda^-1/2).
    """

    width: int  # D
    live: Tensor  # (D',) indices of the non-constant columns
    scale: Tensor  # (D',) 1/std of those columns
    corr: Tensor | None  # (D', D') R, when of full rank (then ``floor`` is set)
    floor: float | None  # proven lower bound on R's smallest eigenvalue (full-rank path)
    basis: Tensor | None  # (D', r) V Lambda^-1/2 (eigh path)
    _chol: Tensor | None = None  # R's lower Cholesky factor, made when first needed

    @classmethod
    def of(cls, cov: Tensor, rank_tol: float, name: str) -> Sphere:
        live, scale, corr = _correlation(cov, name)
        floor = _full_rank_floor(corr, rank_tol)
        if floor is not None:
            return cls(cov.shape[0], live, scale, corr, floor, None)
        evals, evecs = torch.linalg.eigh(corr)
        keep = _kept(evals, rank_tol)
        return cls(cov.shape[0], live, scale, None, None, evecs[:, keep] * evals[keep].rsqrt())

    @property
    def rank(self) -> int:
        return int(self.corr.shape[0] if self.corr is not None else self.basis.shape[1])

    @property
    def deficit(self) -> int:
        return self.width - self.rank

    @property
    def chol(self) -> Tensor | None:
        """R's lower Cholesky factor on the full-rank path (None on the eigh path)."""
        if self._chol is None and self.corr is not None:
            self._chol = torch.linalg.cholesky(self.corr)
        return self._chol

    def reduce(self, a: Tensor) -> Tensor:
        """W^T a W (r, r) for a symmetric (D, D) a."""
        a_s = _scaled(a, self.live, self.scale)
        if self.corr is not None:
            x = torch.linalg.solve_triangular(self.chol, a_s, upper=False)  # L^-1 a_s
            m = torch.linalg.solve_triangular(self.chol, x.T, upper=False)  # L^-1 a_s L^-T
        else:
            m = self.basis.T @ a_s @ self.basis
        return symmetric_part(m)

    def expand(self, v: Tensor) -> Tensor:
        """W v (D, k) for v (r, k)."""
        if self.corr is not None:
            sub = torch.linalg.solve_triangular(self.chol.T, v, upper=True)  # L^-T v
        else:
            sub = self.basis @ v
        return self._embed(sub)

    def _embed(self, sub: Tensor) -> Tensor:
        """The (D, k) coefficients of the raw columns for ``sub`` (D', k) of the standardized
        live ones (constant columns: exact zeros)."""
        out = sub.new_zeros(self.width, sub.shape[1])
        out[self.live] = sub * self.scale[:, None]
        return out

    def slowest(self, a: Tensor, k: int, tol: float = PENCIL_TOL) -> tuple[Tensor, Tensor]:
        """The k smallest eigenvalues (ascending) of W^T a W and their directions W v (D, k):
        SFA's slowest features for the difference covariance ``a`` (D, D).

        A large full-rank R, of which few directions are asked (as in `slowest`), goes
        through `pencil_slowest` (no D^3 step besides one Cholesky of ``a``; ``tol``: its
        residual tolerance); the rest, or a pencil that fails, through `reduce` and
        `slowest`."""
        d = self.rank
        if self.corr is not None and d >= _SUBSPACE_FROM and 3 * (2 * k + 32) <= d:
            a_s = _scaled(a, self.live, self.scale)
            got = pencil_slowest(a_s, self.corr, k, self.floor, tol=tol)
            if got is not None:
                return got[0], self._embed(got[1])
        vals, vecs = slowest(self.reduce(a), k)
        return vals, self.expand(vecs)


#: power steps of the eigenvalue bound in `_full_rank_floor`
_BOUND_STEPS = 8


def _full_rank_floor(corr: Tensor, rank_tol: float) -> float | None:
    """A proven lower bound on the smallest eigenvalue of corr that is above rank_tol times
    its largest, or None when none is found (the eigh path then decides the rank).

    The proof: lambda_max(corr) <= rho(|corr|) <= max_i (|corr| w)_i / w_i for any w > 0
    (Collatz-Wielandt; w from a few power steps on |corr|, which make the bound tight for
    image data, where most correlations are positive), also capped by ||corr||_F; and
    corr - s I has a Cholesky factor exactly when lambda_min > s, here for s = rank_tol
    times that bound (up to the rounding of the factorisation, the level at which eigh
    decides too). So the test never keeps a direction the eigenvalue rule would drop; it
    may send a barely full-rank matrix to the eigh path."""
    n = corr.shape[0]
    a = corr.abs()
    w = torch.ones(n, 1, dtype=corr.dtype, device=corr.device)
    for _ in range(_BOUND_STEPS):
        w = a @ w
        w = w / w.max()
    collatz = float(((a @ w) / w).max())
    floor = rank_tol * min(collatz, float(torch.linalg.matrix_norm(corr)))
    shifted = corr - floor * torch.eye(n, dtype=corr.dtype, device=corr.device)
    _, info = torch.linalg.cholesky_ex(shifted)
    return floor if int(info) == 0 else None


def pencil_slowest(
    a: Tensor, b: Tensor, k: int, floor: float, *, tol: float = PENCIL_TOL, iters: int = 40
) -> tuple[Tensor, Tensor] | None:
    """The k smallest eigenpairs of the symmetric pencil a v = theta b v (b positive
    definite with smallest eigenvalue > ``floor``): values ascending (k,), vectors (D, k)
    with v^T b v = I and v^T a v = diag(theta). For SFA (a: the difference covariance,
    b: the correlation matrix) this is the whitening and the slowest directions in one,
    without forming b^-1/2 a b^-1/2 (two D^3 triangular solves) or decomposing b.

    Inverse subspace iteration w = a^-1 b v on 2k + 32 vectors with a Rayleigh-Ritz step on
    (a, b) per iteration: one Cholesky of a, then per iteration two triangular solves, one
    product with b and a QR (about 6 D^2 (2k + 32) flops). It stops when every wanted
    residual has ||b^-1/2 (a v - theta b v)|| <= ``tol``, the residual of the whitened
    problem (whose eigenvalues, SFA's deltas, lie in [0, 4]), bounding the b^-1/2 norm by
    1 / sqrt(``floor``). ``PENCIL_TOL`` gives the vectors of a full eigh to float64 rounding
    (1 - |cos| < 1e-14 on the benchmark data); ``FLOAT32_PRODUCT_PENCIL_TOL`` stops at
    1 - |cos| ~ 1e-12, below the 1e-10 by which float32 products already move them. None
    when a is not positive definite, the small problem breaks down or ``iters`` pass without
    convergence (the caller then solves another way).
    """
    d = a.shape[0]
    p = min(d, 2 * k + 32)
    chol_a, info = torch.linalg.cholesky_ex(a)
    if int(info) != 0:
        return None
    g = torch.Generator(device=a.device).manual_seed(0)
    bv = b @ torch.randn(d, p, generator=g, dtype=a.dtype, device=a.device)
    scale = 1.0 / math.sqrt(floor)
    for _ in range(iters):
        q, r = torch.linalg.qr(torch.cholesky_solve(bv, chol_a))  # w = a^-1 b v = q r
        aq = torch.linalg.solve_triangular(r, bv, upper=True, left=False)  # a q = b v r^-1
        bq = b @ q
        small_b, info = torch.linalg.cholesky_ex(symmetric_part(q.T @ bq))
        if int(info) != 0 or not bool(torch.isfinite(aq).all()):
            return None
        h = torch.linalg.solve_triangular(small_b, q.T @ aq, upper=False)
        h = torch.linalg.solve_triangular(small_b, h.T, upper=False)  # L^-1 q'aq L^-T
        theta, s = torch.linalg.eigh(symmetric_part(h))
        c = torch.linalg.solve_triangular(small_b.T, s, upper=True)  # b-orthonormal
        v, bv = q @ c, bq @ c
        resid = (aq @ c[:, :k] - bv[:, :k] * theta[:k]).norm(dim=0) * scale
        if float(resid.max()) <= tol:
            return theta[:k], v[:, :k]
    return None


def symmetric_part(m: Tensor) -> Tensor:
    """(m + m^T) / 2 of a matrix (..., D, D), or of each matrix of a batch."""
    return (m + m.mT) * 0.5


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
