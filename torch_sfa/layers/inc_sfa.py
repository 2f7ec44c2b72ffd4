"""Incremental SFA without any (D, D) matrix (Kompella, Luciw & Schmidhuber 2012): a
covariance-free incremental whitening from the leading principal components (CCIPCA, Weng,
Zhang & Hwang 2003) in block form, then the slowest directions of the whitened signal."""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from ..errors import ArgumentError
from .arguments import check_choice, check_half_life, check_int
from .base import FitStats, ProjectionLayer, fitting_mode
from .data import SUPPORTED_DTYPES, as_sequences, check_data, check_starts
from .linalg import fix_signs, symmetric_part
from .online_sfa import ALIGNMENTS, MATCH_MIN_CORR, _greedy_match
from .sfa import _BLOCK_ELEMENTS, require_differences

#: subspace iterations on the first chunk that start the principal subspace
INIT_ITERATIONS = 4


class IncSFA(ProjectionLayer):
    """Incremental linear SFA at O(D * whiten_dim) per frame and in memory:
    ``update(chunk, episode_starts)`` learns from each chunk and re-solves at once.

    Two stages, both chunk-batched (no loop over frames or sequences):

    1. **Whitening** (CCIPCA in block form): the covariance is held only as ``P =
       whiten_dim`` principal directions ``U`` (D, P) with variances ``lam`` (P,). A chunk
       X (centred on the new mean) makes CCIPCA's candid step for all P components at once,
       ``V = a (U diag(lam) + d d^T U) + X^T diag(w) X U`` (a: the weight of the past, d:
       the move of the mean, w: the frames' weights), then orthonormalises V by a QR and an
       SVD of its (P, P) triangle, instead of CCIPCA's sequential deflation: new ``U``,
       ``lam`` = the singular values (at a fixed point V = U diag(lam), the eigenpairs).
    2. **Slow directions**: P is small, so instead of CIMCA's learned minor components the
       layer keeps the exact (P, P) second moment ``G`` of the forward differences
       projected on ``U`` and solves the P-dimensional SFA problem exactly (an eigh of
       ``lam^-1/2 G lam^-1/2``) after every chunk: O(P^3) per chunk, no learning rate of its
       own and no convergence lag behind the whitening. When ``U`` turns into ``U'``, ``G``
       is carried into the new basis as ``R^T G R`` with ``R = U^T U'`` (what ``G`` knew
       outside the old subspace is lost: second order in the basis change per chunk).

    Cost per frame: two (D, P) products (``X U`` and ``X^T Y``, in ``matmul_dtype``),
    the differences' projection is the difference of ``X U``. Per chunk O(D P^2 + P^3).

    Forgetting as in `OnlineSFA`: every frame weighted by ``0.5 ** (age / half_life)``, age
    in frames, the ``N`` sequences of an ``(N, T, D)`` chunk stepping together; the
    learning rate of a chunk is its frames' weight over the total weight, so with
    ``half_life=inf`` it is 1/n (CCIPCA's amnesic average with amnesia 0) and the mean,
    the whitening and the difference moments converge to the batch statistics. The mean
    is tracked exactly (the weighted average). Chunks passed to ``update`` continue the
    previous one in time: the difference from the last frame of the previous chunk to the
    first of this one is used, unless ``episode_starts[..., 0]`` is True or the number of
    sequences changed.

    ``fit``/``partial_fit``/``finalize`` (and `torch_sfa.fit`) learn the same way without
    forgetting and without differences across chunks (a dataset's chunks need not be in
    time order); the first chunk starts the subspace deterministically (its frames spread
    evenly as the start block of ``INIT_ITERATIONS`` subspace iterations of its
    covariance, then Rayleigh-Ritz), so a fit on one tensor is PCA to P dimensions plus
    exact SFA in them. ``finalize`` counts the fitted frames as the most recent
    ``half_life / ln 2`` frames at most, so ``update`` continues from the fitted solution.
    ``update`` before any fit starts from its first chunk.

    Feature identity: each solution is aligned with the previous one (``align`` as in
    `OnlineSFA`, measured by the covariance of the new and the previous outputs on the
    current estimate), so continuous updates keep each output's order and sign and a
    small change of the data makes a small change of the outputs. The default is
    ``"procrustes"`` (the orthogonal rotation of the K outputs closest to the previous
    ones): a solve after every chunk turns near-degenerate slow directions a little each
    time, and ``"match"`` (a signed permutation) passes those turns on to the layers
    above, which in a stack makes them drift (docs/results.md). The first solution
    follows SFA's sign rule (largest coefficient > 0).

    Directions whose variance is at most ``solve_tol`` times the largest are not used
    (constant or rank-deficient input); with fewer usable directions than
    ``out_features``, ``clip=True`` gives exact zero outputs for the missing ones (delta
    inf), otherwise the solve raises.

    Precision: the products with the chunk run in ``matmul_dtype`` (float32 by default),
    on the raw chunk (a centred copy would cost a pass over it); the mean comes off the
    (N T, P) products in float64. Their rounding, ~1e-7 of |x| |U|, is far below a
    chunk's sampling noise unless the input's mean is orders of magnitude above its spread
    (then pass float64 or centre the input). The state is float64: the 1/n averages over
    millions of frames add increments below float32's resolution, and the whitening
    divides by the smallest variances.

    ``solves`` counts the solutions: 1 for a fit, 1 per ``update`` chunk.

    Buffers: ``mean`` (D,), ``projection`` (D, K), ``delta`` (K,) (forward is ``(x - mean)
    @ projection``, differentiable in x); the estimates (``U``, ``lam``, ``G``, weights,
    last frames) are the module's extra state, so a ``state_dict`` round trip
    (``weights_only=True``) resumes exactly.

    Args:
        out_features: K, the slow features kept.
        whiten_dim: P >= K, the principal directions the whitening keeps (<= D).
        half_life: frames; inf never forgets.
        align: ``"procrustes"``, ``"match"``, ``"sign"`` or ``"none"`` (see `OnlineSFA`).
        clip: zero outputs instead of an error when fewer than K directions are usable,
            and ``whiten_dim`` an upper bound (clipped to D) instead of an error.
        rank_tol: relative variance below which a direction is not used (raised to 1e-6
            with float32 products).
        matmul_dtype: dtype of the chunk products.

    Raises:
        torch_sfa.errors.ArgumentError: a bad constructor argument.
        ValueError: bad input (shape, NaN, width change, ``whiten_dim`` > D, too few frames
            in the first chunk), no differences to solve from, too few usable directions.
    """

    _fitted = ("mean", "projection", "delta")

    def __init__(
        self,
        out_features: int,
        *,
        whiten_dim: int | None = None,
        half_life: float = math.inf,
        align: str = "procrustes",
        clip: bool = False,
        rank_tol: float = 1e-10,
        matmul_dtype: torch.dtype = torch.float32,
    ) -> None:
        name = type(self).__name__
        out_features = check_int(name, "out_features", out_features)
        super().__init__(out_features, clip=clip, rank_tol=rank_tol)
        if whiten_dim is None:
            whiten_dim = 2 * out_features
        self.whiten_dim = check_int(name, "whiten_dim", whiten_dim)
        if self.whiten_dim < out_features:
            why = f"must be >= out_features ({out_features})"
            raise ArgumentError(name, "whiten_dim", whiten_dim, why)
        self.half_life = check_half_life(name, "half_life", half_life)
        self.align = check_choice(name, "align", align, ALIGNMENTS)
        self.matmul_dtype = check_choice(name, "matmul_dtype", matmul_dtype, SUPPORTED_DTYPES)
        self._clear()

    def _clear(self) -> None:
        self._est: dict[str, Any] | None = None  # the estimates (see _learn)
        self._tail: Tensor | None = None  # (N, D) last input frame of each sequence
        self.solves = 0  # solutions since construction or reset (one per update chunk)

    @property
    def memory(self) -> float:
        """How many frames the estimates hold at stationarity: 1 / (1 - 0.5^(1/half_life))."""
        if math.isinf(self.half_life):
            return math.inf
        return 1 / -math.expm1(-math.log(2) / self.half_life)

    def reset(self) -> IncSFA:
        super().reset()
        self._clear()
        return self

    # -- the fit contract: learning without forgetting --------------------------------
    def _start_stats(self, x: Tensor) -> FitStats:
        self._est, self._tail = None, None  # a new fit starts new estimates
        return FitStats(x.shape[-1])

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        self._tail = None  # a dataset's chunks need not continue each other
        self._learn(x, starts, forget=False)

    def _solve(self) -> None:
        self._solve_small()

    def finalize(self) -> IncSFA:
        super().finalize()
        est = self._est
        excess = est["n"] / self.memory
        if excess > 1:  # count the fitted data as the most recent `memory` frames
            est["n"] /= excess
            est["nd"] /= excess
        self._tail, self.solves = None, 1
        return self

    stop_training = finalize

    # -- online updates ----------------------------------------------------------------
    def update(self, chunk: Tensor, episode_starts: Tensor | None = None) -> IncSFA:
        """Learn from a chunk (..., T, D) that continues the previous one in time, with
        forgetting, then solve (aligned with the previous solution) and count it in
        ``solves``. Works before any fit; forward is available after the first solve (the
        first chunk with a time difference)."""
        name = type(self).__name__
        x = check_data(name, chunk, min_time=1)
        starts = check_starts(name, episode_starts, x)
        width = None if self._est is None else self._est["U"].shape[0]
        if width is not None and width != x.shape[-1]:
            raise ValueError(
                f"{name}: chunk width changed: expected {width} features "
                f"(dim -1) as in earlier chunks, got {x.shape[-1]}"
            )
        with fitting_mode():
            x3, s3 = as_sequences(x, starts)
            if self._tail is not None and self._tail.shape != x3.shape[::2]:
                self._tail = None  # other sequences: no difference across the boundary
            self._learn(x3, s3, forget=True)
            solved = self._est["nd"] > 0  # else (no differences yet) forward waits
            if solved:
                self._solve_small()
        self._stats = None  # an unfinished partial_fit is abandoned
        self.solves += int(solved)
        return self

    # -- the two stages ------------------------------------------------------------------
    def _learn(self, x: Tensor, starts: Tensor | None, *, forget: bool) -> None:
        """Learn from (N, T, D) in time blocks of bounded size (memory: each block is one
        candid step; exponential weights compose, so the split changes only how often the
        subspace is re-orthonormalised, not the weights)."""
        n, t, d = x.shape
        if self._est is None:
            self._init(x)
        step = max(1, _BLOCK_ELEMENTS // max(1, n * d))
        for a in range(0, t, step):
            s = None if starts is None else starts[:, a : a + step]
            self._learn_block(x[:, a : a + step], s, forget)

    def _init(self, x: Tensor) -> None:
        """Start U, lam and the mean from the first chunk: its frames spread evenly as the
        start block of a few subspace iterations of its covariance, then Rayleigh-Ritz.
        The block's own candid step follows with zero past weight, so it only sets lam."""
        name = type(self).__name__
        n, t, d = x.shape
        p = min(self.whiten_dim, d) if self.clip else self.whiten_dim
        if p > d:
            why = f"must be <= the input width D = {d}"
            raise ArgumentError(name, "whiten_dim", p, why)
        rows = min(n * t, max(1, _BLOCK_ELEMENTS // d))
        if rows <= p:
            raise ValueError(
                f"{name}: the first chunk must hold more than whiten_dim = {p} frames to "
                f"start the whitening, got {n * t}"
            )
        flat = x.reshape(n * t, d)[:rows]
        mean = flat.mean(0, dtype=torch.float64)
        xc = (flat - mean.to(flat.dtype)).to(self.matmul_dtype)
        pick = torch.linspace(0, rows - 1, p, device=x.device).round().long()
        q = xc[pick].T.to(torch.float64)  # (D, P): frames spread over the chunk
        for _ in range(INIT_ITERATIONS):
            q = torch.linalg.qr(self._cov_times(xc, q))[0]
        y = (xc @ q.to(xc.dtype)).to(torch.float64)
        vals, vecs = torch.linalg.eigh(y.T @ y / rows)
        basis = q @ vecs.flip(-1)
        self._est = {
            "mean": mean,
            "U": fix_signs(basis),
            "lam": vals.flip(-1).clamp_min(0),
            "G": torch.zeros(p, p, dtype=torch.float64, device=x.device),
            "n": 0.0,  # total weight of the frames
            "nd": 0.0,  # total weight of the differences
        }

    @staticmethod
    def _cov_times(xc: Tensor, q: Tensor) -> Tensor:
        """xc^T xc q in float64 from products in xc's dtype."""
        return (xc.T @ (xc @ q.to(xc.dtype))).to(torch.float64)

    def _learn_block(self, x: Tensor, starts: Tensor | None, forget: bool) -> None:
        est = self._est
        n, t, d = x.shape
        dt = self.matmul_dtype
        rate = 0.5 ** (n / self.half_life) if forget else 1.0  # per time step
        f64 = dict(dtype=torch.float64, device=x.device)
        if rate < 1:
            w = rate ** torch.arange(t - 1, -1, -1, **f64)  # (T,) weight after this block
            past = rate**t
        else:
            w, past = torch.ones(t, **f64), 1.0
        a, ad = est["n"] * past, est["nd"] * past
        total = a + n * float(w.sum())
        u, lam, mean = est["U"], est["lam"], est["mean"]
        # products with the raw chunk (no centred copy); the means come off in float64
        xf = x.reshape(n * t, d).to(dt)
        wf = w.to(dt).repeat(n)  # (N T,) the frames' weights, sequence-major
        shift = ((wf @ xf).to(torch.float64) - n * float(w.sum()) * mean) / total  # new - old
        y = (xf @ u.to(dt)).to(torch.float64).view(n, t, -1) - mean @ u  # (N, T, P): xc U
        # differences (projected on the old U), the first from the previous block's last frame
        keep = None if starts is None else ~starts
        if self._tail is not None:
            prev = (self._tail.to(dt) @ u.to(dt)).to(torch.float64) - mean @ u
            dy = torch.cat([prev[:, None], y], 1).diff(dim=1)
            dw = w
        else:
            dy = y.diff(dim=1)
            dw = w[1:]
            keep = None if keep is None else keep[:, 1:]
        self._tail = x[:, -1].clone()
        kw = dw.expand(n, -1) if keep is None else dw * keep
        dyf = dy.reshape(-1, dy.shape[-1])
        est["G"] = est["G"] * ad + (dyf * kw.reshape(-1, 1)).T @ dyf
        nd = ad + float(kw.sum())
        # the candid step: V = (past covariance about the new mean + the block's) U
        ys = y - shift @ u  # (N, T, P): centred on the new mean, times U
        wy = (ys * w[:, None]).reshape(n * t, -1)
        xty = (xf.T @ wy.to(dt)).to(torch.float64)  # raw x^T w ys, then x -> x - new mean:
        xty -= torch.outer(mean + shift, wy.sum(0))
        v = (a * (u * lam + torch.outer(shift, shift @ u)) + xty) / total
        q, r = torch.linalg.qr(v)
        ur, s, _ = torch.linalg.svd(r)
        new_u = q @ ur
        new_u = new_u * torch.sign((new_u * u).sum(0) + 1e-300)  # keep each column's sign
        rot = u.T @ new_u  # (P, P): the old basis in the new one
        est["G"] = rot.T @ est["G"] @ rot / max(nd, 1e-300)
        est.update(mean=mean + shift, U=new_u, lam=s, n=total, nd=nd)

    def _solve_small(self) -> None:
        """The P-dimensional SFA problem, solved exactly, aligned with the previous one."""
        name = type(self).__name__
        est = self._est
        require_differences(name, est["nd"])
        lam, u, k = est["lam"], est["U"], self.out_features
        usable = lam > self.solve_tol * lam.max().clamp_min(1e-300)
        idx = usable.nonzero().squeeze(1)
        if idx.numel() < k and not self.clip:
            raise ValueError(
                f"{name}: out_features={k} exceeds the {idx.numel()} usable whitened "
                f"directions (whiten_dim={self.whiten_dim}); pass clip=True to allow it"
            )
        scale = lam[idx].rsqrt()
        gw = est["G"][idx][:, idx] * scale[:, None] * scale
        vals, vecs = torch.linalg.eigh(symmetric_part(gw))
        m = min(k, idx.numel())
        proj = torch.zeros(u.shape[0], k, dtype=torch.float64, device=u.device)
        proj[:, :m] = u[:, idx] @ (vecs[:, :m] * scale[:, None])
        delta = torch.full((k,), math.inf, dtype=torch.float64, device=u.device)
        delta[:m] = vals[:m].clamp_min(0)
        previous = None
        if self.is_fitted:  # float64 even after a cast of the module
            previous = (self.projection.to(torch.float64), self.delta.to(torch.float64))
        self.mean = est["mean"].clone()
        self.projection, self.delta = fix_signs(proj), delta
        if previous is not None and previous[0].shape == proj.shape:
            self._align_to(*previous)

    def _align_to(self, old: Tensor, old_delta: Tensor) -> None:
        """Match the new solution to the previous one (see ``align``), by the covariance of
        their outputs on the current estimate U diag(lam) U^T."""
        if self.align == "none":
            return
        est = self._est
        u, lam, new = est["U"], est["lam"], self.projection
        pu_new, pu_old = u.T @ new, u.T @ old  # (P, K)
        cross = pu_new.T @ (pu_old * lam[:, None])
        if self.align == "sign":
            sign = torch.sign(cross.diagonal())
            sign[sign == 0] = 1
            self.projection = new * sign
        elif self.align == "match":
            old_std = (pu_old * pu_old * lam[:, None]).sum(0).clamp_min(1e-300).sqrt()
            new_std = (pu_new * pu_new * lam[:, None]).sum(0).clamp_min(1e-300).sqrt()
            corr = cross / new_std[:, None] / old_std
            order, sign = _continued(corr)
            if order is None:  # outputs swapped or replaced: the greedy matching
                order, sign = _greedy_match(corr, old_delta.argsort())
            self.projection = new[:, order] * sign
            self.delta = self.delta[order]
        else:  # procrustes, within the usable outputs
            live = torch.isfinite(self.delta)
            left, _, right = torch.linalg.svd(cross[live][:, live])
            rot = left @ right
            aligned = new.clone()
            aligned[:, live] = new[:, live] @ rot
            self.projection = aligned
            g = self._whitened_g_of(aligned[:, live])
            self.delta = self.delta.clone()
            self.delta[live] = g

    def _whitened_g_of(self, proj: Tensor) -> Tensor:
        """The mean squared difference of outputs ``(x - mean) @ proj`` on the estimate."""
        est = self._est
        pu = est["U"].T @ proj
        return ((est["G"] @ pu) * pu).sum(0).clamp_min(0)

    def _apply(self, fn: Any, recurse: bool = True) -> IncSFA:
        """``module.to(device)`` and friends: move the estimates with the buffers, keeping
        their float64 (a dtype cast applies to the fitted buffers only, and the next solve
        writes them in float64 again)."""
        out = super()._apply(fn, recurse)
        device = self.mean.device
        if self._est is not None:
            self._est = {
                k: v.to(device) if isinstance(v, Tensor) else v for k, v in self._est.items()
            }
        if self._tail is not None:
            self._tail = self._tail.to(device)
        return out

    # -- state: the estimates travel as extra state -------------------------------------
    def get_extra_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {"solves": self.solves}
        if self._est is not None:
            state.update({f"est_{k}": v for k, v in self._est.items()})
        if self._tail is not None:
            state["tail"] = self._tail
        if self._stats is not None:
            state["fit_width"] = self._stats.width
        return state

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.solves = int(state.get("solves", 0))
        self._tail = state.get("tail")
        est = {k[4:]: v for k, v in state.items() if k.startswith("est_")}
        if est:
            for key in ("n", "nd"):
                est[key] = float(est[key])
            est = {k: v.clone() if isinstance(v, Tensor) else v for k, v in est.items()}
        self._est = est or None
        width = state.get("fit_width")
        self._stats = None if width is None else FitStats(int(width))

    def extra_repr(self) -> str:
        return (
            f"whiten_dim={self.whiten_dim}, half_life={self.half_life:g}, "
            f"align={self.align!r}, " + super().extra_repr()
        )


def _continued(corr: Tensor) -> tuple[Tensor | None, Tensor]:
    """`_greedy_match` without its loop where the outputs just continue: when each new
    output's best previous slot is a different one, each with |corr| >= MATCH_MIN_CORR,
    the greedy matching takes exactly these pairs (largest first, none taken twice)."""
    best = corr.abs().max(0)  # per previous slot j: the new output it is most like
    k = corr.shape[0]
    rows = corr.abs().argmax(1)  # per new output i: its best slot
    order = best.indices
    if bool((best.values >= MATCH_MIN_CORR).all()) and bool(
        (rows[order] == torch.arange(k, device=corr.device)).all()
    ):
        sign = torch.sign(corr.gather(0, order[None])[0])
        sign[sign == 0] = 1
        return order, sign
    return None, corr.new_ones(k)


__all__ = ["IncSFA"]
