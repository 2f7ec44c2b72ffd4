"""SFA with separate weights per receptive field (MDP's ``Layer`` of SFA nodes), batched."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .base import FitStats
from .linalg import fix_signs, fold_is_safe, folded_bias, output_count, symmetric_part
from .sfa import SFA

#: time steps are processed in blocks of about this many elements (matmul_dtype copies)
_BLOCK_ELEMENTS = 1 << 23


@dataclass
class FieldSFAStats(FitStats):
    """Per-field sums, float64: shift (P, D), sum (P, D), scatter (P, D, D), the difference
    scatter (P, D, D), the sample count n and the kept differences per field nd (P,)."""

    fields: int
    shift: Tensor
    sum: Tensor
    scatter: Tensor
    dscatter: Tensor
    nd: Tensor
    n: int = 0


def _bgram(acc: Tensor, x: Tensor) -> None:
    """acc (P, D, D) float64 += x^T x per field, x (P, M, D): one batched GEMM."""
    acc += torch.bmm(x.transpose(1, 2), x).to(acc.dtype)


class FieldSFA(SFA):
    """Linear SFA fitted separately on every receptive field, in one batched solve.

    Input ``(..., P, T, D)``: P fields (dim -3, e.g. from `torch_sfa.Switchboard`), each a
    sequence of T steps of D features; output ``(..., P, T, K)``, field p projected with
    its own weights. Field p's result is what `torch_sfa.SFA` fitted on field p alone gives
    (same ddof, rank rule, slowest-first order and sign convention; tests/layers/
    test_fields.py checks it against a loop of SFA fits). A plain `SFA` on the same input
    shares one set of weights between the fields instead (statistics pooled, MDP's
    ``CloneLayer``).

    Statistics are batched (P, D, D) float64 sums (``matmul_dtype``: the dtype of the
    chunk products, as in SFA), no loop over fields. The solve works in each field's
    standardized basis: constant columns get scale 0, directions of the correlation
    matrix with eigenvalue <= ``rank_tol`` * the field's largest are given zero weight and
    a difference eigenvalue above every kept one, so one batched eigh per step serves
    every field whatever its rank. All fields give the same K outputs: ``out_features``,
    at most the smallest usable rank over fields with ``clip=True`` (else an error).

    ``shared=True`` keeps each field's own mean but fits one projection for all fields,
    on the within-field statistics (the mean over fields of each field's covariance; the
    pooled differences): weights shared over positions as in MDP's ``CloneLayer``, without
    its position codes. A plain `SFA` after a Switchboard (``CloneLayer``, and
    `hsfa_stack`'s default) pools the raw fields, so a direction that only tells the
    positions apart (a wall in some fields, background in others: constant in time,
    different between fields) has variance but no temporal change, and comes out among the
    slowest features; with too small fields and no clip, deep hierarchies then pass
    position codes instead of the scene (seen at 200x200 Pong with 10-pixel fields and no
    clip: every correlation below 0.03; `hsfa_stack`'s scaled fields and clip avoid it,
    see docs/results.md).

    Takes SFA's arguments and ``shared``. Buffers: ``mean`` (P, D), ``projection``
    (P, D, K) (shared: (D, K)), ``delta`` (P, K) ascending per field (shared: (K,)),
    ``rank_deficit`` (P,) (shared: ()).

    Args:
        out_features: K, the outputs per field (the same for all fields).
        clip: make ``out_features`` an upper bound: at most the smallest usable rank over
            the fields.
        rank_tol: relative eigenvalue threshold, per field.
        matmul_dtype: dtype of the per-chunk products (float64 or float32).
        shared: one projection for all fields (fitted on the within-field statistics)
            instead of one per field.

    Shapes:
        input ``(..., P, T, D)``; output ``(..., P, T, K)``. The number of fields P is
        fixed by the first chunk.

    Examples:
        ```python
        import torch
        import torch_sfa
        from torch import nn

        stack = nn.Sequential(
            torch_sfa.Switchboard((10, 10), field=5, stride=5),  # 4 fields of 25 pixels
            torch_sfa.FieldSFA(3, shared=True),
            torch_sfa.JoinFields(),  # (..., T, 4 * 3)
        )
        x = torch.rand(2, 300, 100).cumsum(1)  # slowly drifting pixels
        torch_sfa.fit(stack, x)
        assert stack(x).shape == (2, 300, 12)
        ```
    """

    _fitted = ("mean", "projection", "delta", "rank_deficit")
    _min_time = 2
    _stats: FieldSFAStats | None

    _chunk_fields = 0  # P of the chunk partial_fit is adding

    def __init__(
        self,
        out_features: int | None = None,
        *,
        clip: bool = False,
        rank_tol: float = 1e-10,
        matmul_dtype: torch.dtype = torch.float64,
        shared: bool = False,
    ) -> None:
        super().__init__(out_features, clip=clip, rank_tol=rank_tol, matmul_dtype=matmul_dtype)
        self.shared = bool(shared)

    # -- shape ------------------------------------------------------------------------
    @property
    def in_features(self) -> int | None:
        return int(self.mean.shape[-1]) if self.is_fitted else None

    @property
    def fields(self) -> int | None:
        """P, known after fitting (or loading a state_dict)."""
        return int(self.mean.shape[0]) if self.is_fitted else None

    def _fields_of(self, x: Tensor) -> int:
        name = type(self).__name__
        if not isinstance(x, Tensor) or x.ndim < 3:
            shape = tuple(x.shape) if isinstance(x, Tensor) else type(x)
            raise ValueError(
                f"{name}: expected (..., P, T, D) input (fields, time, features; e.g. from "
                f"Switchboard), got {shape}"
            )
        return int(x.shape[-3])

    # -- fitting ----------------------------------------------------------------------
    def partial_fit(self, chunk: Tensor, episode_starts: Tensor | None = None) -> FieldSFA:
        p = self._fields_of(chunk)
        if self._stats is not None and self._stats.fields != p:
            raise ValueError(
                f"{type(self).__name__}: chunk has {p} fields (dim -3), earlier chunks "
                f"had {self._stats.fields}"
            )
        self._chunk_fields = p
        return super().partial_fit(chunk, episode_starts)

    def _start_stats(self, x: Tensor) -> FieldSFAStats:
        p = self._chunk_fields
        n, t, d = x.shape
        shift = x.reshape(n // p, p, t, d).sum((0, 2)).to(torch.float64) / (n // p * t)
        zeros = torch.zeros(p, d, d, dtype=torch.float64, device=x.device)
        nd = torch.zeros(p, dtype=torch.float64, device=x.device)
        return FieldSFAStats(d, p, shift, torch.zeros_like(shift), zeros, zeros.clone(), nd)

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        p = self._stats.fields
        n, t, d = x.shape
        x4 = x.reshape(n // p, p, t, d)
        s4 = None if starts is None else starts.reshape(n // p, p, t)
        self._stats.n += (n // p) * t  # every field gets the same samples
        per = _BLOCK_ELEMENTS // max(1, (n // p) * t * d)
        if per >= 1:  # blocks of whole fields (their statistics are separate)
            for f in range(0, p, per):
                fs = slice(f, min(f + per, p))
                s = None if s4 is None else s4[:, fs]
                self._accumulate_block(x4[:, fs], s, skip_first=False, fields=fs)
            return
        step = max(2, _BLOCK_ELEMENTS // max(1, n * d))  # one field is too big: time blocks
        for a in range(0, t, step):
            a0 = max(a - 1, 0)  # one step of overlap for the difference at a
            b = min(a + step, t)
            s = None if s4 is None else s4[:, :, a0:b]
            self._accumulate_block(x4[:, :, a0:b], s, skip_first=a0 < a, fields=slice(0, p))

    def _accumulate_block(
        self, x: Tensor, starts: Tensor | None, skip_first: bool, fields: slice
    ) -> None:
        """Add x (M, P', T, D), the fields ``fields``, to their statistics."""
        st = self._stats
        m, p, t, d = x.shape
        shift = st.shift[fields].to(self.matmul_dtype)[:, None, None, :]
        # one pass: fields first, shifted, in the product dtype
        xs = torch.empty((p, m, t, d), dtype=self.matmul_dtype, device=x.device)
        torch.sub(x.transpose(0, 1), shift, out=xs)
        own = xs[:, :, 1:] if skip_first else xs
        own2 = own.reshape(p, -1, d)
        st.sum[fields] += own2.sum(1).to(torch.float64)
        _bgram(st.scatter[fields], own2)
        if t < 2:
            return
        dx = xs[:, :, 1:] - xs[:, :, :-1]  # (P', M, T-1, D)
        if starts is None:
            st.nd[fields] += m * (t - 1)
        else:
            keep = ~starts[:, :, 1:].transpose(0, 1)  # (P', M, T-1)
            dx.mul_(keep[..., None].to(dx.dtype))
            st.nd[fields] += keep.sum((1, 2)).to(torch.float64)
        _bgram(st.dscatter[fields], dx.reshape(p, -1, d))

    def _solve(self) -> None:
        if self.shared:
            self._solve_shared()
            return
        st = self._stats
        name = type(self).__name__
        if bool((st.nd == 0).any()):
            raise ValueError(
                f"{name}: no time differences to fit in some field: every step is an "
                "episode start or a sequence boundary"
            )
        m = st.sum / st.n
        cov = st.scatter / st.n - m[:, :, None] * m[:, None, :]
        var = cov.diagonal(dim1=1, dim2=2)
        live = var > 0
        if not bool(live.any(1).all()) or not bool(torch.isfinite(var).all()):
            raise ValueError(
                f"{name}: the input of some field is constant (zero covariance); put "
                "torch_sfa.Noise before it, or use SFA (weights shared over the fields)"
            )
        scale = torch.where(live, var.clamp_min(1e-300).rsqrt(), torch.zeros_like(var))
        corr = cov * scale[:, :, None] * scale[:, None, :]
        evals, evecs = torch.linalg.eigh(corr)
        kept = evals > self.solve_tol * evals[:, -1:]
        ranks = kept.sum(1)
        rank = int(ranks.min())
        width = cov.shape[-1]
        k = output_count(name, self.out_features, rank, width - rank, width, self.clip)
        inv_sqrt = torch.where(kept, evals.clamp_min(1e-300).rsqrt(), torch.zeros_like(evals))
        basis = evecs * inv_sqrt[:, None, :]  # (P, D, D): dropped directions are zero columns
        dcov = st.dscatter / st.nd[:, None, None]
        dcov = dcov * scale[:, :, None] * scale[:, None, :]
        white = basis.transpose(1, 2) @ dcov @ basis
        white = symmetric_part(white)
        # dropped directions: eigenvalue above every kept one (trace bounds them), so the
        # ascending eigh lists the kept directions first and K <= rank never reaches them
        big = 1.0 + 2.0 * white.diagonal(dim1=1, dim2=2).sum(1, keepdim=True)
        white = white + torch.diag_embed(torch.where(kept, torch.zeros_like(evals), big))
        dvals, dvecs = torch.linalg.eigh(white)
        proj = scale[:, :, None] * (basis @ dvecs[:, :, :k])
        self.mean = st.shift + m
        self.projection = fix_signs(proj)
        self.delta = dvals[:, :k].clamp_min(0)
        self.rank_deficit = (width - ranks).to(torch.long)

    def _solve_shared(self) -> None:
        """One projection from the within-field covariance and the pooled differences."""
        st = self._stats
        name = type(self).__name__
        m = st.sum / st.n
        cov = (st.scatter / st.n - m[:, :, None] * m[:, None, :]).mean(0)
        nd = float(st.nd.sum())
        if nd == 0:
            raise ValueError(f"{name}: no time differences to fit")
        dcov = symmetric_part(st.dscatter.sum(0)) / nd  # full products: symmetric to rounding
        self._solve_from(st.shift + m, cov, dcov)

    # -- forward ------------------------------------------------------------------------
    def forward(self, x: Tensor) -> Tensor:
        x = self._check_forward(x)
        p = self._fields_of(x)
        if p != self.fields:
            raise ValueError(
                f"{type(self).__name__}: fitted on {self.fields} fields (dim -3), got "
                f"input of shape {tuple(x.shape)}"
            )
        proj = self.projection.to(x.dtype)
        if self.shared and (x.dtype == torch.float64 or fold_is_safe(self.mean, self.projection)):
            # one GEMM over all fields (a feature-major x is read in place), then the
            # per-field bias -mean_p @ P
            bias = folded_bias(self.mean, self.projection, x.dtype)  # (P, K)
            y = torch.mm(x.reshape(-1, x.shape[-1]), proj).view(*x.shape[:-1], proj.shape[1])
            return y + bias[:, None, :]
        mean = self.mean.to(x.dtype)[:, None, :]
        return (x - mean) @ proj

    def extra_repr(self) -> str:
        shared = ", shared=True" if self.shared else ""
        return f"fields={self.fields}{shared}, {super().extra_repr()}"
