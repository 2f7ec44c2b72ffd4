"""Temporal layers: frame differences, time-delay embeddings and an echo-state reservoir.

Each keeps the time axis (dim -2) of its (..., T, D) input, so it sits anywhere in a stack
and the experiment's analysis (eta, correlations on (B, T, K) outputs) works unchanged.
Each runs two ways that agree (tested):

- ``forward(x, episode_starts=None)``: whole sequences. Nothing crosses t=0 or an episode
  start (``episode_starts[..., t]`` True): a difference is 0 there, a delay repeats the
  episode's first step, the reservoir starts from the zero state. ``takes_episode_starts``
  marks these layers: `torch_sfa.fit`, the experiment's analysis and the online learner
  hand them the starts (`torch_sfa.fitting`), as a rollout resets them per episode; a
  plain ``forward(x)`` runs through episode starts. ``transform_starts`` leaves the
  starts as they are, so the next SFA drops only the difference at each start and keeps
  those after it. (Marking the steps after a start as starts too, as `TimeFrames` does,
  removes every difference they take part in: on Pong, SFA after `Difference` then
  returned the rare mixed steps as its slowest features, each |r| <= 0.05 with the game
  state.)
- ``step(x (N, D), state) -> (y (N, D'), state)``: one time step of N episodes, for
  rollouts (`step_layers`); ``initial_state(x)`` is the state before an episode's first
  step. States are tuples of tensors whose first dim is the episode, so a caller can keep
  the rows of the episodes still running.

`FirstFeatures` (the first k columns) is here too: with `Difference` it makes the policy
input "k slowest features and their differences" (``features.deltas``). `DifferenceSFA`
(`torch_sfa.layers.difference_sfa`), SFA fitted on the differences beside the kept
inputs, follows the same conventions (``features.velocities``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from ..errors import ArgumentError
from ..seeding import seeded_generator
from .arguments import (
    check_choice,
    check_int,
    check_nonnegative,
    check_positive,
    check_seed,
)
from .base import FitLayer, FitStats
from .data import check_float

State = tuple[Tensor, ...]

__all__ = [
    "Difference",
    "TimeDelay",
    "EchoState",
    "FirstFeatures",
    "is_temporal",
    "step_layers",
    "takes_starts",
    "run_with_starts",
]


def is_temporal(module: Any) -> bool:
    """Whether ``module`` keeps state over time steps (has ``step`` and ``initial_state``)."""
    return isinstance(module, nn.Module) and all(
        callable(getattr(module, name, None)) for name in ("step", "initial_state")
    )


def _check_sequences(name: str, x: Any, starts: Tensor | None) -> Tensor | None:
    """(..., T, D) float input and its episode starts (..., T) bool, or None."""
    check_float(name, x)
    if x.ndim < 2:
        raise ValueError(f"{name}: expects (..., T, D) input, got {x.ndim}-D {tuple(x.shape)}")
    if starts is None:
        return None
    if not isinstance(starts, Tensor) or starts.shape != x.shape[:-1]:
        shape = tuple(starts.shape) if isinstance(starts, Tensor) else type(starts).__name__
        raise ValueError(
            f"{name}: episode_starts must have shape {tuple(x.shape[:-1])} (the input without "
            f"its feature dim), got {shape}"
        )
    return starts.to(device=x.device, dtype=torch.bool)


def _episode_first(starts: Tensor | None, shape: tuple[int, ...], device: Any) -> Tensor:
    """Index (along dim -1 of ``shape`` = (..., T)) of the first step of each step's
    episode: the last start at or before t, or 0."""
    t = torch.arange(shape[-1], device=device).expand(shape)
    if starts is None:
        return torch.zeros(shape, dtype=torch.long, device=device)
    marked = torch.where(starts, t, torch.zeros_like(t))
    return marked.cummax(-1).values


class OneStepDifference:
    """The sequence forward, the rollout step and the starts of a layer whose output is
    ``self._out(x, d)``, d the one-step time difference (`time_difference`; 0 at t=0, at
    each episode start and at an episode's first rollout step). A mixin before the
    nn.Module (or the layer) class: `Difference`, `torch_sfa.layers.DifferenceSFA`."""

    takes_episode_starts = True

    def _out(self, x: Tensor, d: Tensor) -> Tensor:
        raise NotImplementedError

    def forward(self, x: Tensor, episode_starts: Tensor | None = None) -> Tensor:
        starts = _check_sequences(type(self).__name__, x, episode_starts)
        return self._out(x, time_difference(x, starts))

    def transform_starts(self, starts: Tensor) -> Tensor:
        """Unchanged: one output step per input step (see the module docstring)."""
        return starts

    def initial_state(self, x: Tensor) -> State:
        return (torch.zeros_like(x), torch.zeros(x.shape[0], dtype=torch.bool, device=x.device))

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        prev, started = state
        d = torch.where(started.unsqueeze(-1), x - prev, torch.zeros_like(x))
        return self._out(x, d), (x, torch.ones_like(started))


class Difference(OneStepDifference, nn.Module):
    """Frame differences: ``[x_t, x_t - x_(t-1)]`` (``mode="both"``, shape (..., T, 2D)) or
    ``x_t - x_(t-1)`` alone (``mode="difference"``, (..., T, D)).

    The difference is 0 where x_(t-1) is not in the same episode: at t=0 and at each
    episode start (``episode_starts[..., t]``), and at an episode's first step of a
    rollout. A velocity read off positions: SFA on ``[x, dx]`` can return the velocity
    of a slow oscillation as a feature as slow as the position (tests/layers/
    test_temporal.py). Stateless in ``forward``; ``step`` keeps the previous input.
    """

    def __init__(self, mode: str = "both") -> None:
        super().__init__()
        self.mode = check_choice("Difference", "mode", mode, ("both", "difference"))

    def _out(self, x: Tensor, d: Tensor) -> Tensor:
        return torch.cat((x, d), -1) if self.mode == "both" else d

    def extra_repr(self) -> str:
        return f"mode={self.mode!r}"


def time_difference(x: Tensor, starts: Tensor | None) -> Tensor:
    """``x_t - x_(t-1)`` along dim -2 of (..., T, D), 0 at t=0 and wherever
    ``starts[..., t]`` (an episode's first step)."""
    d = torch.zeros_like(x)
    d[..., 1:, :] = x[..., 1:, :] - x[..., :-1, :]
    if starts is not None:
        d = d.masked_fill(starts.unsqueeze(-1), 0.0)
    return d


class TimeDelay(nn.Module):
    """A time-delay embedding that keeps the time axis: step t gives
    ``[x_(t-(frames-1)*gap), ..., x_(t-gap), x_t]`` (oldest first, as `TimeFrames`),
    shape (..., T, frames*D).

    A delayed step before the episode's first one (t=0, an episode start, a rollout's
    first steps) is that first step, as the environments' time frame repeats an episode's
    first frame. Unlike `TimeFrames` it needs no window of T >= (frames-1)*gap+1 steps,
    and ``step`` keeps the last (frames-1)*gap inputs, so it also runs in rollouts.
    """

    takes_episode_starts = True

    def __init__(self, frames: int = 3, gap: int = 1) -> None:
        super().__init__()
        self.frames = check_int("TimeDelay", "frames", frames)
        self.gap = check_int("TimeDelay", "gap", gap)

    @property
    def reach(self) -> int:
        """How many steps back the oldest delayed copy is."""
        return (self.frames - 1) * self.gap

    def forward(self, x: Tensor, episode_starts: Tensor | None = None) -> Tensor:
        starts = _check_sequences(type(self).__name__, x, episode_starts)
        t = x.shape[-2]
        first = _episode_first(starts, x.shape[:-1], x.device)
        now = torch.arange(t, device=x.device).expand(x.shape[:-1])
        parts = []
        for i in range(self.frames):
            lag = (self.frames - 1 - i) * self.gap
            idx = torch.maximum(now - lag, first)
            parts.append(torch.gather(x, -2, idx.unsqueeze(-1).expand(x.shape)))
        return torch.cat(parts, -1)

    def transform_starts(self, starts: Tensor) -> Tensor:
        """Unchanged (see the module docstring)."""
        return starts

    def initial_state(self, x: Tensor) -> State:
        n, d = x.shape
        history = x.new_zeros(n, self.reach, d)
        return history, torch.zeros(n, dtype=torch.bool, device=x.device)

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        history, started = state
        fresh = x.unsqueeze(1).expand_as(history)
        history = torch.where(started.view(-1, 1, 1), history, fresh)
        window = torch.cat((history, x.unsqueeze(1)), 1)  # (N, reach + 1, D), oldest first
        y = window[:, :: self.gap].reshape(x.shape[0], -1)
        return y, (window[:, 1:], torch.ones_like(started))

    def extra_repr(self) -> str:
        return f"frames={self.frames}, gap={self.gap}"


@dataclass
class _InputStats(FitStats):
    count: int
    total: Tensor  # (D,) float64
    squares: Tensor  # (D,) float64, of the values shifted by ``shift``
    shift: Tensor  # (D,) the first chunk's mean


class EchoState(FitLayer):
    """A fixed random recurrent reservoir (echo-state network; the thesis' chapter-6
    proposal for giving SFA a memory of the past).

    ``h_t = (1 - leak) h_(t-1) + leak * tanh(W_in u_t + W h_(t-1) + b)`` with the input
    standardized per column (``u = (x - mean) / scale``, fitted: the only thing fitting
    does, so ``input_scaling`` means the same for pixels and for unit-variance features).
    ``W_in`` (units, D) is Gaussian / sqrt(D) times ``input_scaling``; ``W`` (units, units)
    Gaussian, rescaled to ``spectral_radius`` (< 1 for a fading memory); ``b`` uniform in
    +-``bias_scaling``. All are drawn at ``finalize`` from ``seed`` (a `torch.Generator` on
    the CPU in float64, so a seed gives the same reservoir on every device; None: fresh
    entropy). The state is 0 before t=0, at each episode start and before a rollout's
    first step. Output (..., T, units), or ``[x_t, h_t]`` with ``include_input``.

    The loop over time is inherent; every step is one batched matmul over all sequences.
    Buffers: ``mean``, ``scale`` (D,), ``w_in`` (units, D), ``w`` (units, units), ``bias``.
    """

    _fitted = ("mean", "scale", "w_in", "w", "bias")
    takes_episode_starts = True
    _stats: _InputStats | None

    def __init__(
        self,
        units: int = 100,
        *,
        spectral_radius: float = 0.9,
        input_scaling: float = 1.0,
        leak_rate: float = 1.0,
        bias_scaling: float = 0.0,
        include_input: bool = False,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        name = "EchoState"
        self.units = check_int(name, "units", units)
        self.spectral_radius = check_nonnegative(name, "spectral_radius", spectral_radius)
        self.input_scaling = check_positive(name, "input_scaling", input_scaling)
        self.leak_rate = check_positive(name, "leak_rate", leak_rate)
        if self.leak_rate > 1:
            raise ArgumentError(name, "leak_rate", leak_rate, "must be in (0, 1]")
        self.bias_scaling = check_nonnegative(name, "bias_scaling", bias_scaling)
        self.include_input = bool(include_input)
        self.seed = check_seed(name, "seed", seed)

    @property
    def out_features(self) -> int:
        width = self.in_features or 0
        return self.units + (width if self.include_input else 0)

    # -- fitting: the input's mean and std, then the draw ---------------------------------
    def _start_stats(self, x: Tensor) -> _InputStats:
        d = x.shape[-1]
        shift = x.reshape(-1, d).double().mean(0)
        zeros = torch.zeros(d, dtype=torch.float64, device=x.device)
        return _InputStats(d, 0, zeros, zeros.clone(), shift)

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        st = self._stats
        flat = x.reshape(-1, x.shape[-1]).double() - st.shift
        st.count += flat.shape[0]
        st.total += flat.sum(0)
        st.squares += flat.square().sum(0)

    def _solve(self) -> None:
        st = self._stats
        mean = st.total / st.count
        var = (st.squares / st.count - mean.square()).clamp_min(0)
        std = var.sqrt()
        device = st.shift.device
        d, r = st.width, self.units
        g = seeded_generator(self.seed)
        w_in = torch.randn(r, d, generator=g, dtype=torch.float64) / math.sqrt(d)
        w = torch.randn(r, r, generator=g, dtype=torch.float64)
        radius = float(torch.linalg.eigvals(w).abs().max())
        w = w * (self.spectral_radius / radius) if radius > 0 else w
        bias = (2 * torch.rand(r, generator=g, dtype=torch.float64) - 1) * self.bias_scaling
        self.mean = mean + st.shift
        self.scale = torch.where(std > 1e-12 * (1 + self.mean.abs()), std, torch.ones_like(std))
        self.w_in = (w_in * self.input_scaling).to(device)
        self.w = w.to(device)
        self.bias = bias.to(device)

    # -- running ------------------------------------------------------------------------
    def _drive(self, x: Tensor) -> Tensor:
        """W_in u + b for every step at once: (..., units)."""
        u = (x - self.mean.to(x.dtype)) / self.scale.to(x.dtype)
        return u @ self.w_in.to(x.dtype).T + self.bias.to(x.dtype)

    def _update(self, h: Tensor, drive: Tensor, w_t: Tensor) -> Tensor:
        new = torch.tanh(drive + h @ w_t)
        if self.leak_rate == 1.0:
            return new
        return (1 - self.leak_rate) * h + self.leak_rate * new

    def _out(self, x: Tensor, h: Tensor) -> Tensor:
        return torch.cat((x, h), -1) if self.include_input else h

    def forward(self, x: Tensor, episode_starts: Tensor | None = None) -> Tensor:
        x = self._check_forward(x)
        starts = _check_sequences(type(self).__name__, x, episode_starts)
        drive = self._drive(x)  # (..., T, units)
        w_t = self.w.to(x.dtype).T
        h = drive.new_zeros(*drive.shape[:-2], self.units)
        states = []
        for t in range(x.shape[-2]):
            if starts is not None:
                h = h.masked_fill(starts[..., t].unsqueeze(-1), 0.0)
            h = self._update(h, drive[..., t, :], w_t)
            states.append(h)
        return self._out(x, torch.stack(states, -2))

    def transform_starts(self, starts: Tensor) -> Tensor:
        """Unchanged: within a fit the state runs on through an episode start (the reservoir
        forgets the old episode at its fading-memory rate)."""
        return starts

    def initial_state(self, x: Tensor) -> State:
        return (x.new_zeros(x.shape[0], self.units),)

    def step(self, x: Tensor, state: State) -> tuple[Tensor, State]:
        x = self._check_forward(x)
        h = self._update(state[0], self._drive(x), self.w.to(x.dtype).T)
        return self._out(x, h), (h,)

    def extra_repr(self) -> str:
        return (
            f"units={self.units}, spectral_radius={self.spectral_radius}, "
            f"input_scaling={self.input_scaling}, leak_rate={self.leak_rate}, "
            f"seed={self.seed}, {super().extra_repr()}"
        )


class FirstFeatures(nn.Module):
    """The first ``k`` features (dim -1): e.g. an SFA stack's k slowest outputs (SFA sorts
    them slowest first), before a `Difference` that adds their time differences."""

    def __init__(self, k: int) -> None:
        super().__init__()
        self.k = check_int("FirstFeatures", "k", k)

    def forward(self, x: Tensor) -> Tensor:
        if x.shape[-1] < self.k:
            raise ValueError(
                f"FirstFeatures: needs at least k={self.k} features (dim -1), got shape "
                f"{tuple(x.shape)}"
            )
        return x[..., : self.k]

    def extra_repr(self) -> str:
        return f"k={self.k}"


def step_layers(
    layers: Sequence[nn.Module],
    x: Tensor,
    states: list[State | None],
    rows: Tensor | None = None,
    episodes: int | None = None,
) -> tuple[Tensor, list[State | None]]:
    """One time step of ``x`` (M, D) through ``layers``; ``states`` holds one entry per layer
    (None for a stateless layer, or for a temporal one before its first step); the
    list is updated in place. ``rows`` (M,) says which of the ``episodes`` episodes the M rows of
    x are (None: all, in order): a temporal layer's state has one row per episode, and
    only the given rows step, so episodes that have finished keep theirs. Any other layer
    is called on the (M, D) batch."""
    for i, layer in enumerate(layers):
        if not is_temporal(layer):
            x = layer(x)
            continue
        full = states[i]
        if full is None:
            n = x.shape[0] if episodes is None else int(episodes)
            full = layer.initial_state(x.new_zeros(n, x.shape[-1]))
        if rows is None:
            x, full = layer.step(x, full)
        else:
            x, part = layer.step(x, tuple(s[rows] for s in full))
            # out of place: a state may alias an earlier step's input
            full = tuple(s.index_copy(0, rows, p) for s, p in zip(full, part, strict=True))
        states[i] = full
    return x, states


class EpisodeStepper:
    """``module`` run one time step at a time for ``episodes`` episodes begun together: its
    temporal layers keep one state row per episode (`step_layers`); a module without
    temporal layers is simply called. ``stepper(x (M, D), rows (M,) | None) -> (M, k)``."""

    def __init__(self, module: nn.Module, episodes: int) -> None:
        from torch_sfa.fitting import leaves

        layers = leaves(module)
        self.module = module
        self.layers = layers if any(is_temporal(m) for m in layers) else None
        self.states: list[State | None] = [None] * len(layers)
        self.episodes = int(episodes)

    def __call__(self, x: Tensor, rows: Tensor | None = None) -> Tensor:
        if self.layers is None:
            return self.module(x)
        return step_layers(self.layers, x, self.states, rows, self.episodes)[0]


def takes_starts(layers: Sequence[nn.Module]) -> bool:
    """Whether any of ``layers`` reads episode starts (``takes_episode_starts``): only then
    does a sequence need `run_with_starts` instead of the stack's own forward."""
    return any(getattr(m, "takes_episode_starts", False) for m in layers)


def run_with_starts(layers: Sequence[nn.Module], x: Tensor, starts: Tensor | None) -> Tensor:
    """``x`` (..., T, D) through ``layers`` in order, handing the episode starts to every
    layer with ``takes_episode_starts`` (what a forward inside `torch_sfa.fit` or the
    experiment's analysis does not do) and carrying them along ``transform_starts``."""
    for layer in layers:
        if starts is not None and getattr(layer, "takes_episode_starts", False):
            x = layer(x, episode_starts=starts)
        else:
            x = layer(x)
        if starts is not None and hasattr(layer, "transform_starts"):
            starts = layer.transform_starts(starts)
    return x
