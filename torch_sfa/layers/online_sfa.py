"""Online SFA: linear SFA whose statistics keep learning, with exponential forgetting, and
whose solutions stay aligned with the previous ones, so a policy on top keeps its inputs."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

import torch
from torch import Tensor

from ..errors import ArgumentError
from .arguments import check_choice, check_half_life, check_int
from .base import fitting_mode
from .data import as_sequences, check_data, check_starts
from .linalg import Moments, add_gram, symmetric
from .sfa import _BLOCK_ELEMENTS, SFA, SFAStats, require_differences

#: how a new solution is matched to the previous one (see `OnlineSFA`)
ALIGNMENTS = ("match", "procrustes", "sign", "none")
#: the buffers a solve sets: what a held solution (``hold``) keeps until `commit`
_SOLUTION = ("mean", "projection", "delta", "rank_deficit")


class OnlineSFA(SFA):
    """Linear SFA that keeps learning: ``update(chunk, episode_starts)`` adds a chunk with
    exponential forgetting and re-solves every ``solve_every`` frames.

    The statistics are SFA's exact sufficient statistics (float64 count, sum and scatter of
    the samples, second moment of the forward differences), with every frame weighted by
    ``0.5 ** (age / half_life)``: age counts frames, and the ``N`` sequences of an ``(N, T, D)``
    chunk step together, so one time step of a chunk ages the statistics by ``N`` frames.
    The window thus holds about ``half_life / ln 2`` frames whatever the batch size. A solve
    is SFA's solve of those weighted moments (the same whitening, rank rule and
    ``out_features``/``clip``), so with ``half_life=inf`` it is batch SFA on all frames seen.
    One rule is added: a column that was constant over every frame since the last solve
    is constant now (exact zero coefficients), because forgetting never takes the variance
    of a pixel that went dark to exactly zero, and the unit-free rank would whiten its
    fading past back to unit variance.

    ``fit``/``partial_fit``/``finalize`` (and `torch_sfa.fit`) are batch SFA without
    forgetting (chunks of a dataset need not be in time order); ``finalize`` keeps the
    statistics, counted as the most recent ``half_life / ln 2`` frames at most, so that
    ``update`` continues from the fitted solution. Chunks passed to ``update`` continue the
    previous one in time, sequence by sequence: the difference from the last frame of the
    previous chunk to the first of this one is used, unless ``episode_starts[..., 0]`` is
    True or the number of sequences changed.

    Feature identity across solves (``align``), measured by the covariance of the new and
    the previous outputs on the current statistics: ``"match"`` (default) keeps SFA's
    solution and only reorders and flips it, each new output to the previous slot it
    correlates with most (greedy on |r|, pairs of |r| >= 0.5), so every output stays one
    SFA feature and a policy's input j keeps its meaning while the data change a little;
    new outputs like no previous one (after a drift) fill the slots left slowest first, so
    the slots a policy reads (the slowest at fit time) get the new slowest features;
    ``"procrustes"`` rotates the K outputs by the orthogonal matrix that maps them best
    onto the previous ones (they stay white, span the new slow subspace and change least),
    which after a large change mixes the new features to imitate stale ones (a feature
    spread over several outputs); ``"sign"`` keeps SFA's slowest-first order and flips each output
    whose correlation with the previous output of the same index is negative; ``"none"``
    uses SFA's sign rule. After "match" and "procrustes" ``delta`` follows the outputs'
    order, so it is not sorted.

    Held solutions: with ``hold`` True (set by `torch_sfa.online.update` under the "swap"
    schedule) a solve keeps serving the old solution and holds the new one, aligned to the
    served one, until `commit`; `pending_solution` serves the held one inside a block, so
    layers above can learn on the stack that will be served. The held buffers are part of
    the extra state.

    Memory: two (D, D) float64 matrices (per kept block in window mode), and per update
    one ``matmul_dtype`` copy of a time block of the chunk (about 8M elements, as in
    `SFA`). Cost per frame: two halves of (D, D) products; a solve is SFA's solve (an
    eigendecomposition of
    (D, D)). State: the fitted buffers, plus the statistics as the module's extra state, so
    ``state_dict`` round trips resume online learning exactly.
    """

    def __init__(
        self,
        out_features: int | None = None,
        *,
        half_life: float = math.inf,
        window: int | None = None,
        solve_every: int = 10_000,
        align: str = "match",
        clip: bool = False,
        rank_tol: float = 1e-10,
        matmul_dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__(out_features, clip=clip, rank_tol=rank_tol, matmul_dtype=matmul_dtype)
        name = type(self).__name__
        self.half_life = check_half_life(name, "half_life", half_life)
        self.solve_every = check_int(name, "solve_every", solve_every)
        self.window = None if window is None else check_int(name, "window", window)
        if self.window is not None and not math.isinf(self.half_life):
            why = "cannot be given with a finite half_life: choose one way to forget"
            raise ArgumentError(name, "window", window, why)
        self._blocks: list[SFAStats] = []  # window mode: the finished blocks, oldest first
        self.align = check_choice(name, "align", align, ALIGNMENTS)
        self._tail: Tensor | None = None  # (N, D) last input frame of each sequence
        self._since_solve = 0  # frames added since the last solve
        self._recent: Tensor | None = None  # (2, D) min and max of each column since then
        self.solves = 0  # solves since construction or reset (fit counts one)
        #: hold new solutions as pending instead of serving them (`online.update`'s "swap")
        self.hold = False
        self._pending: dict[str, Tensor] | None = None  # a held solution's buffers

    @property
    def memory(self) -> float:
        """How many frames the statistics hold at stationarity: ``window``, or the total
        weight 1 / (1 - 0.5^(1/half_life)) of exponential forgetting (inf: all)."""
        if self.window is not None:
            return float(self.window)
        if math.isinf(self.half_life):
            return math.inf
        return 1 / -math.expm1(-math.log(2) / self.half_life)

    @property
    def max_blocks(self) -> int:
        """Window mode: the finished blocks of about ``solve_every`` frames kept."""
        return max(1, round(self.window / self.solve_every)) if self.window else 0

    def reset(self) -> OnlineSFA:
        super().reset()
        self._tail, self._since_solve, self.solves, self._recent = None, 0, 0, None
        self._blocks, self._pending = [], None
        return self

    # -- batch fit: SFA's, keeping the statistics for update ---------------------------
    def finalize(self) -> OnlineSFA:
        stats = self._stats
        if stats is not None and self.window is not None:
            self._blocks, self._stats = [stats], None  # the fitted data: one block
            with fitting_mode():
                self._solve()
        else:
            super().finalize()  # solves and frees self._stats
            self._stats = stats
            excess = stats.moments.n / self.memory
            if excess > 1:  # count the fitted data as the most recent `memory` frames
                self._scale(1 / excess)
        self._tail, self._since_solve, self.solves, self._recent = None, 0, 1, None
        return self

    stop_training = finalize

    # -- online updates --------------------------------------------------------------
    def update(self, chunk: Tensor, episode_starts: Tensor | None = None) -> OnlineSFA:
        """Add a chunk (..., T, D) that continues the previous one in time, forgetting the
        older frames, and re-solve (with alignment) once ``solve_every`` frames have come
        in since the last solve. Works before any fit: forward is available after the
        first solve."""
        name = type(self).__name__
        x = check_data(name, chunk, min_time=1)
        starts = check_starts(name, episode_starts, x)
        held = self._stats or (self._blocks[-1] if self._blocks else None)
        if held is not None and held.width != x.shape[-1]:
            raise ValueError(
                f"{name}: chunk width changed: expected {held.width} features "
                f"(dim -1) as in earlier chunks, got {x.shape[-1]}"
            )
        with fitting_mode():
            x3, s3 = as_sequences(x, starts)
            n, t, d = x3.shape
            if self._tail is not None and self._tail.shape != (n, d):
                self._tail = None  # other sequences: no difference across the boundary
            if self._stats is None:
                self._stats = self._start_stats(x3)
            step = max(1, _BLOCK_ELEMENTS // max(1, n * d))
            for a in range(0, t, step):
                self._add_block(x3[:, a : a + step], None if s3 is None else s3[:, a : a + step])
            self._since_solve += n * t
            if self._since_solve >= self.solve_every:
                self.solve()
        return self

    def solve(self) -> OnlineSFA:
        """Solve from the current statistics now, aligned with the previous solution."""
        name = type(self).__name__
        if self._stats is None and not self._blocks:
            raise ValueError(f"{name}: nothing to solve: no data was given to update or fit")
        with fitting_mode():
            served = self._solution() if self.is_fitted else None
            if self.window is not None:
                if self._stats is not None:  # the current block is finished
                    self._blocks.append(self._stats)
                    self._stats = None
                del self._blocks[: max(0, len(self._blocks) - self.max_blocks)]
            else:
                self._recentre()
            self._solve()
            if served is not None:
                self._align_to(served["mean"], served["projection"], served["delta"])
                if self.hold:  # keep serving the old one until commit
                    self._pending = self._solution()
                    self._serve(served)
        self._since_solve, self._recent = 0, None
        self.solves += 1
        return self

    def _solution(self) -> dict[str, Tensor]:
        """The buffers a solve sets, as served now."""
        return {k: getattr(self, k) for k in _SOLUTION}

    def _serve(self, solution: dict[str, Tensor]) -> None:
        for k, v in solution.items():
            setattr(self, k, v)

    @property
    def has_pending(self) -> bool:
        """Whether a solution is held back (``hold``) until `commit`."""
        return self._pending is not None

    def commit(self) -> bool:
        """Serve the held solution (if any) from now on; True when there was one."""
        if self._pending is None:
            return False
        self._serve(self._pending)
        self._pending = None
        return True

    @contextlib.contextmanager
    def pending_solution(self) -> Iterator[OnlineSFA]:
        """Within the block, forward uses the held solution (the served one if none):
        how the layers above a held layer learn on the stack that will be served."""
        if self._pending is None:
            yield self
            return
        served = self._solution()
        self._serve(self._pending)
        try:
            yield self
        finally:
            self._serve(served)

    def _add_block(self, x: Tensor, starts: Tensor | None) -> None:
        """Forget by the block's age, then add its frames (weights by age within it) and
        its differences, the first one from the previous block's last frame."""
        st = self._stats
        mom = st.moments
        n, t, d = x.shape
        xs = mom.shifted(x.reshape(n * t, d)).view(n, t, d)
        keep = None if starts is None else ~starts
        if self._tail is not None:
            prev = mom.shifted(self._tail)[:, None]
            dx = torch.cat([prev, xs], 1).diff(dim=1)
        else:
            dx = xs.diff(dim=1)
            keep = None if keep is None else keep[:, 1:]
        first = t - dx.shape[1]  # the step index of dx[:, 0]
        self._tail = x[:, -1].clone()
        flat = x.reshape(n * t, d)
        seen = torch.stack([flat.amin(0), flat.amax(0)]).to(torch.float64)
        if self._recent is not None:
            seen = torch.stack(
                [torch.minimum(seen[0], self._recent[0]), torch.maximum(seen[1], self._recent[1])]
            )
        self._recent = seen
        rate = 0.5 ** (n / self.half_life)  # per time step
        if rate < 1:
            self._scale(rate**t)
            age = torch.arange(t - 1, -1, -1, device=x.device, dtype=torch.float64)
            w = rate**age  # (T,) weight of step t after this block
        else:
            w = None
        self._add_rows(mom, xs, w)
        dxw = dx if w is None else dx * w[first:].sqrt().to(dx.dtype)[None, :, None]
        if keep is not None:
            dxw = dxw[keep]
            st.nd += float(keep.sum()) if w is None else float((keep * w[first:]).sum())
        else:
            dxw = dxw.reshape(-1, d)
            st.nd += dxw.shape[0] if w is None else n * float(w[first:].sum())
        if dxw.shape[0]:
            add_gram(st.dscatter, dxw)

    @staticmethod
    def _add_rows(mom: Any, xs: Tensor, w: Tensor | None) -> None:
        n, t, d = xs.shape
        if w is None:
            mom.add(xs.reshape(-1, d))
            return
        mom.n += n * float(w.sum())
        mom.sum += torch.einsum("ntd,t->d", xs, w.to(xs.dtype)).to(torch.float64)
        add_gram(mom.scatter, (xs * w.sqrt().to(xs.dtype)[None, :, None]).reshape(-1, d))

    def _scale(self, factor: float) -> None:
        """Multiply every accumulated weight by factor (forgetting)."""
        st = self._stats
        mom = st.moments
        mom.n *= factor
        mom.sum *= factor
        mom.scatter *= factor
        st.dscatter *= factor
        st.nd *= factor

    def _solve(self) -> None:
        """SFA's solve, with the columns that were constant in every frame since the last
        solve treated as constant (exact zero coefficients): forgetting never brings a
        variance to exactly zero, so without this a pixel that went dark in a drift would
        keep its old, ever smaller variance and be whitened back to unit variance."""
        mean, cov, dcov = self._moments()
        recent = self._recent
        if recent is not None and not bool((recent[1] > recent[0]).all()):
            live = (recent[1] > recent[0]).to(torch.float64)
            mask = live[:, None] * live
            cov, dcov = cov * mask, dcov * mask
        self._solve_from(mean, cov, dcov)

    def _moments(self) -> tuple[Tensor, Tensor, Tensor]:
        """(mean, covariance, difference covariance) of the statistics held now: SFA's of
        the weighted ones, or in window mode the kept blocks merged exactly (Chan et al.)."""
        if self.window is None:
            return super()._moments()
        blocks = self._blocks
        if len(blocks) == 1:
            return super()._moments(blocks[0])
        nd = sum(b.nd for b in blocks)
        require_differences(type(self).__name__, nd)
        dcov = sum(symmetric(b.dscatter) for b in blocks) / nd
        parts = [(b.moments.n, *b.moments.mean_cov()) for b in blocks]
        n = sum(p[0] for p in parts)
        mean = sum(w * m for w, m, _ in parts) / n
        cov = sum(w * (c + torch.outer(m - mean, m - mean)) for w, m, c in parts) / n
        return mean, cov, dcov

    def _recentre(self) -> None:
        """Move the shift to the current mean (exact), so a drifting mean never makes the
        shifted sums large against the covariance."""
        mom = self._stats.moments
        if mom.n <= 0:
            return
        m = mom.sum / mom.n
        mom.scatter = symmetric(mom.scatter).sub_(torch.outer(m, m).mul_(mom.n))
        mom.shift = mom.shift + m
        mom.sum = torch.zeros_like(mom.sum)

    def _align_to(
        self, old_mean: Tensor, old_projection: Tensor, old_delta: Tensor | None = None
    ) -> None:
        """Match the new solution to the previous one (see ``align``)."""
        new = self.projection
        if self.align == "none" or old_projection.shape != new.shape:
            return
        _, cov, dcov = self._moments()
        cross = new.T @ cov @ old_projection  # (K, K): covariance of new and old outputs
        if self.align == "sign":
            sign = torch.sign(cross.diagonal())
            sign[sign == 0] = 1
            self.projection = new * sign
            return
        if self.align == "match":
            old_std = (old_projection.T @ cov @ old_projection).diagonal().clamp_min(1e-300)
            slots = None if old_delta is None else old_delta.argsort()
            order, sign = _greedy_match(cross / old_std.sqrt(), slots)
            self.projection = new[:, order] * sign
            self.delta = self.delta[order]
            return
        u, _, vh = torch.linalg.svd(cross)
        aligned = new @ (u @ vh)
        self.projection = aligned
        self.delta = ((dcov @ aligned) * aligned).sum(0).clamp_min(0)

    # -- state: the statistics travel as extra state ------------------------------------
    def get_extra_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {"since_solve": self._since_solve, "solves": self.solves}
        if self._stats is not None:
            state.update(_stats_state(self._stats))
        if self._blocks:
            state["blocks"] = [_stats_state(b) for b in self._blocks]
        if self._tail is not None:
            state["tail"] = self._tail
        if self._recent is not None:
            state["recent"] = self._recent
        if self._pending is not None:
            state["pending"] = dict(self._pending)
        return state

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self._since_solve = int(state.get("since_solve", 0))
        self.solves = int(state.get("solves", 0))
        self._tail = state.get("tail")
        self._recent = state.get("recent")
        self._stats = _stats_of(state, self.matmul_dtype) if "scatter" in state else None
        self._blocks = [_stats_of(b, self.matmul_dtype) for b in state.get("blocks", [])]
        self._pending = state.get("pending")

    def extra_repr(self) -> str:
        return (
            f"half_life={self.half_life:g}, solve_every={self.solve_every}, align={self.align!r}, "
            + super().extra_repr()
        )


#: "match" pairs a new output with a previous slot only above this |correlation|
MATCH_MIN_CORR = 0.5


def _greedy_match(corr: Tensor, free_slots: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """For corr (K, K), the correlation of the new outputs (rows, slowest first) with the
    previous ones (columns): ``order`` (K,), the new output for each previous slot, and its
    ``sign``. Pairs of |corr| >= MATCH_MIN_CORR are taken largest first; the new outputs
    left (no longer like any previous one, e.g. after a drift) fill the slots left in
    slowness order, slowest into the previous slowest (``free_slots``: the slots in
    ascending previous delta; None: slot order). A loop over the K features."""
    k = corr.shape[0]
    left = corr.abs().clone()
    order = torch.full((k,), -1, dtype=torch.long, device=corr.device)
    sign = torch.ones(k, dtype=corr.dtype, device=corr.device)
    taken = torch.zeros(k, dtype=torch.bool, device=corr.device)
    for _ in range(k):
        best = int(left.argmax())
        i, j = divmod(best, k)
        if float(left[i, j]) < MATCH_MIN_CORR:
            break
        order[j] = i
        taken[i] = True
        if corr[i, j] < 0:
            sign[j] = -1
        left[i, :] = -1
        left[:, j] = -1
    slots = torch.arange(k, device=corr.device) if free_slots is None else free_slots
    rest = iter(int(i) for i in (~taken).nonzero().squeeze(1))
    for j in slots.tolist():
        if order[j] < 0:
            order[j] = next(rest)
    return order, sign


def _stats_state(st: SFAStats) -> dict[str, Any]:
    mom = st.moments
    return {
        "width": st.width,
        "shift": mom.shift,
        "sum": mom.sum,
        "scatter": mom.scatter,
        "n": float(mom.n),
        "dscatter": st.dscatter,
        "nd": float(st.nd),
    }


def _stats_of(state: dict[str, Any], matmul_dtype: torch.dtype) -> SFAStats:
    mom = Moments(
        state["shift"].clone(),
        state["sum"].clone(),
        state["scatter"].clone(),
        matmul_dtype,
        float(state["n"]),
    )
    return SFAStats(int(state["width"]), mom, state["dscatter"].clone(), float(state["nd"]))


__all__ = ["OnlineSFA", "ALIGNMENTS"]
