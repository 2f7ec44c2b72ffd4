"""Online learning of a whole stack: `update` feeds one chunk through a stack whose
`OnlineSFA` or `IncSFA` layers keep learning; `online_sfa_stack` is the thesis stack built
from either.

How a stack stays consistent while its layers adapt: a layer's statistics hold its input
as the lower layers produced it when each frame came in.

- ``schedule="sweep"`` (the consistent one): one layer learns at a time, bottom-up, one
  ``solve_every`` block each, while the layers below it are frozen. With
  ``window=solve_every`` a layer's statistics then come from exactly one lower solution,
  the current one, and each solve is batch SFA on the last block (a streamed layer-wise
  refit). A change of the world reaches the top after one sweep (layers x block frames).
  Between two turns the layers above a refitted layer are stale (fitted on the old
  outputs below): the served stack is briefly half refitted.
- ``schedule="swap"``: the sweep, double-buffered. A turn's solution is held back
  (`OnlineSFA.hold`); the layers above learn on the held solutions below, and when the
  top layer has solved, every layer serves its new solution at once (`OnlineSFA.commit`).
  The served stack is then always one whole layer-wise refit, never half of one; a change
  of the world is served after one or two sweeps.
- ``schedule="cascade"``: every layer learns from every chunk, so the statistics of layer
  i mix the outputs of several past solutions of the layers below. Alignment (a new
  solution matched to the previous one) and forgetting bound the mix; with a long memory
  the stack holds (docs/results.md, "Online SFA"), with a short one the quadratic layers
  overfit, their solutions jump between solves and the mix degrades the stack.

A layer that has not solved yet stops the pass: the layers above it wait for its outputs.

`IncSFA` layers (covariance-free, no periodic solve: a small exact solve after every chunk)
learn from every chunk that reaches them under every schedule: each chunk changes them by
its share of the memory only, so a layer above sees its input drift continuously, and its
own forgetting bounds how many past lower solutions its statistics mix (the cascade's
consistency argument). The schedule only decides among the `OnlineSFA` layers. An IncSFA
layer counts as solved from its first chunk (``solves`` counts its chunks).
"""

from __future__ import annotations

import math

from torch import Tensor, nn

from .errors import ArgumentError
from .fitting import TRAIN_DURING_FIT, _apply, leaves
from .layers import IncSFA, OnlineSFA
from .layers.arguments import (
    check_choice,
    check_half_life,
    check_int,
    check_matmul_dtype,
)
from .layers.base import fitting_mode, is_fittable
from .layers.data import check_starts
from .layers.noise import Relative
from .layers.online_sfa import ALIGNMENTS
from .stacks import INPUT_NOISE_RELATIVE, INPUT_NOISE_STD, NOISE_RELATIVE, NOISE_STD, ThesisStack

__all__ = ["update", "online_layers", "online_sfa_stack", "SCHEDULES", "KINDS"]


#: the layers that learn online
ONLINE_LAYERS = (OnlineSFA, IncSFA)
#: what `online_sfa_stack` builds its SFA layers from
KINDS = ("exact", "incsfa")


def online_layers(module: nn.Module) -> list[OnlineSFA | IncSFA]:
    """The `OnlineSFA` and `IncSFA` layers of a (nested) nn.Sequential, bottom-up."""
    return [m for m in leaves(module) if isinstance(m, ONLINE_LAYERS)]


#: how `update` shares a chunk among the OnlineSFA layers of a stack
SCHEDULES = ("cascade", "sweep", "swap")


def update(
    module: nn.Module,
    chunk: Tensor,
    episode_starts: Tensor | None = None,
    *,
    schedule: str = "cascade",
) -> nn.Module:
    """One online step of a stack: ``chunk`` (..., T, D), continuing the previous chunk in
    time sequence by sequence, goes up the stack once; other layers run as in
    `torch_sfa.fit` (Noise and dropout in training mode, the rest in eval mode). A fittable
    layer that cannot learn online (e.g. SFA) must be fitted already and stays as it is.

    `IncSFA` layers update from every chunk that reaches them, under every schedule (see
    the module docstring).

    ``schedule``: ``"cascade"``: every `OnlineSFA` updates from its input (and re-solves
    when due). ``"sweep"``: only one layer learns at a time, the one with the fewest solves
    (the lowest on ties), so layers take turns bottom-up, one ``solve_every`` block each;
    the layers below it are frozen while it accumulates, so with ``window=solve_every``
    every solve is batch SFA on the last block exactly as the current lower layers
    produce it (a streamed refit, layer by layer), and a frame costs one layer's products.
    ``"swap"``: the sweep with held solutions, all served together when the top layer has
    solved (module docstring). Leaving ``"swap"`` serves any held solution at once.

    Returns the module in eval mode. Raises TypeError for a module with neither
    `OnlineSFA` nor `IncSFA` layers.
    """
    layers = leaves(module)
    if not any(isinstance(m, ONLINE_LAYERS) for m in layers):
        raise TypeError(
            f"update: {type(module).__name__} holds no OnlineSFA or IncSFA layer; "
            "nothing learns online"
        )
    if schedule not in SCHEDULES:
        raise ValueError(f"update: schedule must be one of {SCHEDULES}, got {schedule!r}")
    exact = [m for m in layers if isinstance(m, OnlineSFA)]
    swap = schedule == "swap"
    for m in exact:
        m.hold = swap
        if not swap:
            m.commit()
    active = None
    if schedule in ("sweep", "swap") and exact:
        solves = [m.solves for m in exact]
        active = exact[solves.index(min(solves))]
    top_solves = exact[-1].solves if exact else 0
    starts = check_starts("update", episode_starts, chunk)
    module.train()
    for m in layers:
        if not isinstance(m, (*ONLINE_LAYERS, *TRAIN_DURING_FIT)):
            m.eval()
    try:
        with fitting_mode():
            x = chunk
            for m in layers:
                if isinstance(m, OnlineSFA):
                    if active is None or m is active:
                        m.update(x, starts)
                        if not m.is_fitted or m is active:
                            break  # the layers above wait for its first solve / their turn
                    m.eval()
                elif isinstance(m, IncSFA):
                    m.update(x, starts)
                    if not m.is_fitted:
                        break  # no time difference yet: the layers above wait
                    m.eval()
                elif is_fittable(m) and not getattr(m, "is_fitted", True):
                    raise ValueError(
                        f"update: {type(m).__name__} is not fitted and cannot learn online; "
                        "fit the stack first (torch_sfa.fit) or use OnlineSFA or IncSFA"
                    )
                if swap and isinstance(m, OnlineSFA):
                    with m.pending_solution():  # the layers above learn the next stack
                        x, starts = _apply(m, x, starts)
                else:
                    x, starts = _apply(m, x, starts)
        if swap and exact and active is exact[-1] and exact[-1].solves > top_solves:
            for m in exact:  # the top has solved: serve the whole refit at once
                m.commit()
    finally:
        module.eval()
    return module


def online_sfa_stack(
    layers: int = 5,
    out_features: int = 32,
    noise_std: float = NOISE_STD,
    degree: int = 2,
    noise_relative: Relative | bool = NOISE_RELATIVE,
    seed: int | None = None,
    input_noise_std: float = INPUT_NOISE_STD,
    input_noise_relative: Relative | bool = INPUT_NOISE_RELATIVE,
    half_life: float = math.inf,
    window: int | None = None,
    solve_every: int = 10_000,
    align: str | None = None,
    kind: str = "exact",
    whiten_dim: int = 64,
    matmul_dtype: str = "float32",
) -> nn.Sequential:
    """`torch_sfa.sfa_stack` with online layers: the same layers and the same batch fit,
    then `update`. ``kind="exact"``: `OnlineSFA` layers (``half_life`` or ``window``,
    ``solve_every``, ``align``, ``matmul_dtype`` as in `sfa_stack`); ``kind="incsfa"``:
    `IncSFA` layers (``half_life``, ``align``, ``whiten_dim``: an upper bound, clipped to
    each layer's input width; ``window`` must be None and ``solve_every`` is not used).
    ``align=None``: the layer's default ("match" for OnlineSFA, "procrustes" for IncSFA)."""
    owner = "online_sfa_stack"
    settings = ThesisStack.checked(
        owner,
        layers,
        out_features,
        noise_std,
        degree,
        noise_relative,
        seed,
        input_noise_std,
        input_noise_relative,
    )
    half_life = check_half_life(owner, "half_life", half_life)
    solve_every = check_int(owner, "solve_every", solve_every)
    kind = check_choice(owner, "kind", kind, KINDS)
    if align is None:
        align = "procrustes" if kind == "incsfa" else "match"
    align = check_choice(owner, "align", align, ALIGNMENTS)
    dtype = check_matmul_dtype(owner, "matmul_dtype", matmul_dtype)
    whiten_dim = check_int(owner, "whiten_dim", whiten_dim)
    if kind == "incsfa":
        if window is not None:
            why = "is not supported with kind='incsfa' (IncSFA forgets with half_life only)"
            raise ArgumentError(owner, "window", window, why)
        if whiten_dim < settings.out_features:
            why = f"must be >= out_features ({settings.out_features})"
            raise ArgumentError(owner, "whiten_dim", whiten_dim, why)

        def inc() -> IncSFA:
            return IncSFA(
                settings.out_features,
                whiten_dim=whiten_dim,
                half_life=half_life,
                align=align,
                clip=True,
            )

        return settings.build(inc)
    if window is not None:
        window = check_int(owner, "window", window)
        if not math.isinf(half_life):
            why = "cannot be given with a finite half_life: choose one way to forget"
            raise ArgumentError(owner, "window", window, why)

    def sfa() -> OnlineSFA:
        return OnlineSFA(
            settings.out_features,
            clip=True,
            half_life=half_life,
            window=window,
            solve_every=solve_every,
            align=align,
            matmul_dtype=dtype,
        )

    return settings.build(sfa)
