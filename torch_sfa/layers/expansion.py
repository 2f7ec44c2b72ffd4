"""Polynomial expansion: all monomials of degree 1..d (no constant), vectorized."""

from __future__ import annotations

from math import comb

import torch
from torch import Tensor, nn

from .arguments import check_int
from .data import check_float


def monomial_indices(n: int, k: int, device: torch.device | None = None) -> Tensor:
    """(C(n+k-1, k), k) variable indices of the degree-k monomials, i1 <= ... <= ik, in
    lexicographic order (itertools.combinations_with_replacement order)."""
    idx = torch.arange(n, device=device)[:, None]
    for _ in range(k - 1):
        last = idx[:, -1]
        counts = n - last
        rows = idx.repeat_interleave(counts, 0)
        starts = torch.cumsum(counts, 0) - counts
        offset = torch.arange(rows.shape[0], device=device) - starts.repeat_interleave(counts)
        idx = torch.cat([rows, (last.repeat_interleave(counts) + offset)[:, None]], 1)
    return idx


class PolynomialExpansion(nn.Module):
    """All monomials of degree 1..``degree`` of the input features, no constant term.

    Order (sklearn's PolynomialFeatures without its leading 1): the n linear terms, then
    for each degree k = 2..d the products x[i1]*...*x[ik] with i1 <= ... <= ik in
    lexicographic order (degree 2: x0x0, x0x1, ..., x0x(n-1), x1x1, ...), as listed by
    `monomial_indices`. Output width C(n+d, d) - 1.

    Forward works feature-major: in that order the degree-k monomials starting with x_i
    are x_i times a contiguous suffix of the degree-(k-1) rows, so each degree takes n
    broadcast products of whole row blocks (no per-monomial work and no gather; ~2.5x
    faster than gathering with index tensors at 4096 rows). The result is a transposed
    (non-contiguous) view, which the next SFA consumes without a copy. Below
    ``gather_below`` rows it gathers with cached index tensors instead (faster there).

    Stateless: nothing to fit, differentiable, any leading dims.

    Args:
        degree: the highest monomial degree d (>= 1).

    Shapes:
        input ``(..., n)`` float32 or float64; output ``(..., C(n + d, d) - 1)``
        (`output_size`).

    Examples:
        ```python
        import torch
        import torch_sfa

        x = torch.tensor([[2.0, 3.0]])
        y = torch_sfa.PolynomialExpansion(2)(x)  # x0, x1, x0x0, x0x1, x1x1
        assert y.tolist() == [[2, 3, 4, 6, 9]]
        ```
    """

    #: below this many rows, forward gathers with index tensors instead: for small batches
    #: (rollouts of a few active episodes) the per-variable loop's launch cost dominates
    gather_below = 128

    def __init__(self, degree: int = 2) -> None:
        super().__init__()
        self.degree = check_int(type(self).__name__, "degree", degree)
        self._index_cache: dict[tuple[int, str], list[Tensor]] = {}

    def _indices(self, n: int, device: torch.device) -> list[Tensor]:
        key = (n, str(device))
        if key not in self._index_cache:
            self._index_cache[key] = [
                monomial_indices(n, k, device).T.contiguous() for k in range(2, self.degree + 1)
            ]
        return self._index_cache[key]

    def _gathered(self, x2: Tensor) -> Tensor:
        """(N, n) -> (N, width) by row gathers of the feature-major input: one product per
        degree, no loop over n."""
        xt = x2.T.contiguous()
        parts = [xt]
        for idx in self._indices(x2.shape[1], x2.device):
            prod = xt[idx[0]]
            for row in idx[1:]:
                prod = prod * xt[row]
            parts.append(prod)
        return torch.cat(parts, 0).T

    def output_size(self, n: int) -> int:
        """Number of output features for n inputs: C(n+d, d) - 1."""
        return comb(n + self.degree, self.degree) - 1

    def forward(self, x: Tensor) -> Tensor:
        name = type(self).__name__
        check_float(name, x)
        if x.ndim < 1 or x.shape[-1] == 0:
            raise ValueError(f"{name}: expects (..., D) input with D >= 1, got {tuple(x.shape)}")
        if self.degree == 1:
            return x
        n, lead = x.shape[-1], x.shape[:-1]
        if x.numel() < self.gather_below * n:
            return self._gathered(x.reshape(-1, n)).reshape(*lead, self.output_size(n))
        xt = x.reshape(-1, n).T.contiguous()  # (n, N): rows are features
        return monomials_along(xt, self.degree, 0).T.reshape(*lead, self.output_size(n))

    def extra_repr(self) -> str:
        return f"degree={self.degree}"


class QuadraticExpansion(PolynomialExpansion):
    """PolynomialExpansion(degree=2): linear terms, then x_i*x_j for i <= j.

    ``(..., n)`` -> ``(..., n + n (n + 1) / 2)``: 32 features become 560. MDP's
    ``QuadraticExpansionNode``.
    """

    def __init__(self) -> None:
        super().__init__(degree=2)

    def extra_repr(self) -> str:
        return ""


def monomials_along(x: Tensor, degree: int, dim: int, out: Tensor | None = None) -> Tensor:
    """All monomials of degree 1..``degree`` of the features that lie along ``dim`` of x,
    in `PolynomialExpansion`'s order, along the same dim: x (n features at ``dim``) ->
    C(n+d, d) - 1 there. In that order the degree-k monomials starting with x_i are x_i
    times a contiguous suffix of the degree-(k-1) ones, so each degree takes n broadcast
    products of whole slabs (no per-monomial work, no gather). Used feature-major ((n, N),
    dim 0) by `PolynomialExpansion`, on blocks of images ((n, N, H, W), dim 0) by
    `torch_sfa.layers.field_levels` and on (N, n, H, W) images (dim 1) in its autograd
    path. Written into one buffer unless autograd needs the
    parts: ``out`` if given, whose first n entries along ``dim`` must already hold x (x is
    then usually that view of it: the caller saves the copy)."""
    n = x.shape[dim]
    width = comb(n + degree, degree) - 1
    grad = torch.is_grad_enabled() and x.requires_grad
    if out is None and not grad:
        shape = list(x.shape)
        shape[dim] = width
        out = x.new_empty(shape)
        out.narrow(dim, 0, n).copy_(x)
    elif grad:
        out = None
    blocks, prev, off = [x], x, n
    for k in range(2, degree + 1):
        m_prev = prev.shape[dim]
        parts = []
        for i in range(n):
            # degree-(k-1) monomials whose first index is >= i: the last C(n-i+k-2, k-1)
            count = comb(n - i + k - 2, k - 1)
            suffix = prev.narrow(dim, m_prev - count, count)
            xi = x.narrow(dim, i, 1)
            if out is None:
                parts.append(xi * suffix)
            else:
                dst = out.narrow(dim, off, count)
                torch.mul(xi, suffix, out=dst)
                parts.append(dst)
                off += count
        m = sum(p.shape[dim] for p in parts)
        prev = torch.cat(parts, dim) if out is None else out.narrow(dim, off - m, m)
        blocks.append(prev)
    return torch.cat(blocks, dim) if out is None else out
