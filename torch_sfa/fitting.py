"""fit(module, data): layer-by-layer fitting of an nn.Sequential, like an MDP Flow.

The rules `fit` follows, in one place:

- Structure: the leaves of nested nn.Sequential containers, in order (`leaves`). Any other
  module is one leaf; a leaf that is not itself fittable but holds fittable layers (an
  nn.ModuleList, a custom wrapper) is refused with a TypeError naming it, since fit cannot
  know the order its forward uses them in.
- Modes: fittable layers, `torch_sfa.Noise` and torch's dropout layers (the regularisers
  whose training-mode noise is the point, `TRAIN_DURING_FIT`) run in training mode; every
  other module (BatchNorm, custom modules) runs in eval mode, so fitting changes no state
  but that of the fitted layers. The module is returned in eval mode. A fittable layer
  with ``fit_on_clean_input = True`` (`torch_sfa.DifferenceSFA`: a head that reads
  the stack's features as they will be served) is fitted on the outputs of the layers
  before it with those regularisers off (`clean_input`): in memory from the data again,
  from a stream in its own pass.
- Randomness: every seeded `Noise` is reseeded at the start (`Noise.reseed`), so a fit is a
  function of the stack's configuration, its seeds and the data: refitting gives the
  state a fresh stack would get. A stream is re-run once per fittable layer, and each
  pass is reseeded too, so layer i sees the noise its fitted prefix saw (as in memory,
  where the data passes each layer once): a one-chunk stream fits what memory fits.
- Failure: if fitting stops early (an error, KeyboardInterrupt), every layer whose fit did
  not finish in this call is reset (unfitted), in memory and streaming alike; the layers
  before it keep their new fit. Bad arguments (episode starts of the wrong shape, an
  empty batch) are refused at entry, before any layer changes.
- Speed: a stream's fitted prefix runs through `run_layers`, which computes a regular
  Switchboard and the fitted shared SFA after it as one strided convolution (equal up to
  float rounding), so the fields are materialized only to fit the layer that reads them.
- Runs without autograd and outside inference mode (fitted buffers are ordinary tensors),
  also when called under ``torch.inference_mode()``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from itertools import chain
from typing import Any

from torch import Tensor, nn

from .layers.base import fitting_mode, is_fittable
from .layers.data import Chunk, check_nonempty, check_starts, is_stream_factory, iter_chunks
from .layers.field_levels import match_levels, run_levels
from .layers.fields import can_project, rows_before_join
from .layers.noise import Noise

#: `fit` keeps a stream's prefix output in memory once it fits this (see `fit`)
CACHE_BYTES = 1 << 30

#: leaf types that keep training mode during `fit` (everything else not fitted runs in eval)
TRAIN_DURING_FIT: tuple[type[nn.Module], ...] = (Noise, nn.modules.dropout._DropoutNd)


def clean_input(m: nn.Module) -> bool:
    """Whether ``m`` is fitted on its input as an eval-mode prefix gives it (the
    `TRAIN_DURING_FIT` regularisers before it off): ``fit_on_clean_input = True``."""
    return bool(getattr(m, "fit_on_clean_input", False))


@contextmanager
def _regularisers_off(layers: Sequence[nn.Module]) -> Iterator[None]:
    """The `TRAIN_DURING_FIT` modules in ``layers`` in eval mode, restored after."""
    found = [n for m in layers for n in m.modules() if isinstance(n, TRAIN_DURING_FIT)]
    modes = [n.training for n in found]
    for n in found:
        n.eval()
    try:
        yield
    finally:
        for n, mode in zip(found, modes, strict=True):
            n.train(mode)


def leaves(module: nn.Module) -> list[nn.Module]:
    """The layers of a (nested) nn.Sequential in order; any other module is one leaf.

    These are the layers `fit` visits: ``leaves(nn.Sequential(a, nn.Sequential(b, c)))``
    is ``[a, b, c]``.
    """
    if isinstance(module, nn.Sequential):
        return [leaf for child in module for leaf in leaves(child)]
    return [module]


def _check_leaves(layers: list[nn.Module]) -> None:
    """Refuse a non-fittable leaf that wraps fittable layers (fit would skip them)."""
    for m in layers:
        if is_fittable(m):
            continue
        inner = next(((p, s) for p, s in m.named_modules() if p and is_fittable(s)), None)
        if inner is not None:
            kind = type(m).__name__
            raise TypeError(
                f"fit: {kind} is not an nn.Sequential and not fittable, but holds the fittable "
                f"{type(inner[1]).__name__} at '{inner[0]}'; fit looks only into nn.Sequential "
                f"(it cannot know the order {kind} uses its layers in): put the layers in an "
                f"nn.Sequential, or give {kind} reset/partial_fit/finalize"
            )


def _check_chunk(x: Any, s: Any) -> Chunk:
    """A chunk as it enters fit: not empty, its episode starts matching it."""
    if isinstance(x, Tensor):
        check_nonempty("fit", x)
        s = check_starts("fit", s, x)
    elif s is not None:
        raise TypeError(f"fit: episode_starts given for a chunk that is not a tensor: {type(x)}")
    return x, s


def _apply(m: nn.Module, x: Tensor, starts: Tensor | None) -> Chunk:
    """Run one layer on a chunk and carry the episode starts onto its time axis; a layer
    with ``takes_episode_starts`` (the temporal layers) gets them, so its differences,
    delays and reservoir state never cross an episode start, as in a rollout."""
    if starts is not None and getattr(m, "takes_episode_starts", False):
        y = m(x, episode_starts=starts)
    else:
        y = m(x)
    if starts is None:
        return y, None
    if hasattr(m, "transform_starts"):
        return y, m.transform_starts(starts)
    if y.shape[:-1] != starts.shape:
        raise ValueError(
            f"fit: {type(m).__name__} changed the time axis from {tuple(starts.shape)} to "
            f"{tuple(y.shape[:-1])} but has no transform_starts() for the episode starts"
        )
    return y, starts


def fit(
    module: nn.Module,
    data: Any,
    *,
    episode_starts: Any = None,
    on_layer: Callable[[int, nn.Module], None] | None = None,
    cache_bytes: int = CACHE_BYTES,
) -> nn.Module:
    """Fit `module` (an nn.Sequential, possibly nested, or a single layer) layer by layer.

    Layer i is fitted on the output of layers < i: each layer for which `is_fittable`
    holds gets ``reset()``, ``partial_fit(chunk, starts)`` per chunk and ``finalize()``; the
    others pass data through (modes, seeds, failures and containers: see the module
    docstring). `data` is a tensor (B, T, D) or (T, D), a list of chunks, or a callable
    returning a fresh iterable of chunks; a chunk is a tensor or a (tensor, episode_starts)
    pair. In-memory data is propagated once (each chunk is replaced by the current layer's
    output); a stream is re-run through the fitted prefix for every fittable layer, so
    memory stays one chunk plus statistics, until the input of a fittable layer (the fitted
    prefix's output for the whole stream) fits ``cache_bytes``: it is then kept in memory
    and the rest is fitted as in-memory data (e.g. a hierarchical network's top, whose
    input is small but whose prefix is the whole hierarchy); 0 never keeps it. Returns the
    module in eval mode.
    ``on_layer(i, layer)`` is called after each fittable layer is fitted (e.g. to count
    layers in a progress bar); ``i`` is the layer's index among the leaves.

    Args:
        module: the stack: an nn.Sequential (nested ones are flattened, `leaves`) or one
            layer.
        data: a tensor ``(B, T, D)`` or ``(T, D)``; a list of chunks; or a callable
            returning a fresh iterable of chunks (a stream, re-run once per fittable
            layer). A chunk is a tensor or a ``(tensor, episode_starts)`` pair.
        episode_starts: bool ``(B, T)`` (or ``(T,)``) for a tensor ``data``, or a list
            matching a list of chunks; True at t drops the difference ``x[t] - x[t-1]``.
            With a stream the starts travel in the chunks.
        on_layer: called as ``on_layer(i, layer)`` after each fitted layer.
        cache_bytes: keep a stream's prefix output in memory once it fits this many bytes
            (0: never).

    Returns:
        ``module``, fitted and in eval mode.

    Raises:
        TypeError: ``data`` of another type, a leaf that is not fittable but holds
            fittable layers (fit cannot know their order), or episode starts for a chunk
            that is not a tensor.
        ValueError: episode starts of the wrong shape or an empty batch (before any layer
            changes), ``episode_starts`` together with a stream, or a layer's own error
            (its rank, no time differences, ...); the unfinished layers are then reset.

    Examples:
        ```python
        import torch
        import torch_sfa
        from torch import nn

        x = torch.randn(8, 400, 6).cumsum(1)  # 8 sequences of a 6-D random walk
        starts = torch.zeros(8, 400, dtype=torch.bool)
        starts[:, 200] = True  # a reset in the middle of every sequence
        stack = nn.Sequential(torch_sfa.SFA(4), torch_sfa.QuadraticExpansion(), torch_sfa.SFA(2))
        torch_sfa.fit(stack, x, episode_starts=starts)
        assert stack(x).shape == (8, 400, 2)

        chunks = list(zip(x.chunk(4), starts.chunk(4)))  # (tensor, starts) pairs
        torch_sfa.fit(stack, lambda: iter(chunks))  # a stream: the same fit
        ```
    """
    layers = leaves(module)
    _check_leaves(layers)
    fittable = [i for i, m in enumerate(layers) if is_fittable(m)]
    stream = is_stream_factory(data)
    if stream and episode_starts is not None:
        raise ValueError(
            "fit: with a stream factory, episode_starts must travel with the chunks "
            "as (tensor, starts) tuples"
        )
    chunks = (
        [] if stream else [_check_chunk(x, s) for x, s in iter_chunks("fit", data, episode_starts)]
    )
    finished: set[int] = set()

    def done(i: int, m: nn.Module) -> None:
        finished.add(i)
        if on_layer is not None:
            on_layer(i, m)

    module.train()
    for m in layers:
        if not (is_fittable(m) or isinstance(m, TRAIN_DURING_FIT)):
            m.eval()
    for m in module.modules():
        if isinstance(m, Noise):
            m.reseed()
    try:
        with fitting_mode():
            if stream:
                _fit_stream(layers, fittable, data, done, cache_bytes)
            else:
                _fit_in_memory(layers, fittable, chunks, done)
    except BaseException:
        for i in fittable:
            if i not in finished:
                layers[i].reset()
        module.eval()
        raise
    return module.eval()


def _fit_in_memory(
    layers: list[nn.Module], fittable: list[int], chunks: list[Chunk], done: Any
) -> None:
    last = fittable[-1] if fittable else -1
    # the chunks as they entered fit (the caller's data, unless fit converted it), for the
    # layers fitted on clean inputs: their prefix runs on them again, the noise off
    originals = list(chunks) if any(clean_input(layers[i]) for i in fittable) else []
    for i, m in enumerate(layers[: last + 1]):
        if i in fittable:
            if clean_input(m):
                with _regularisers_off(layers[:i]):
                    _fit_layer(m, (run_layers(layers[:i], x, s) for x, s in originals))
            else:
                _fit_layer(m, chunks)
            done(i, m)
        if i < last:
            for j, (x, s) in enumerate(chunks):
                chunks[j] = _apply(m, x, s)  # drop our reference to the input chunk


def _fit_stream(
    layers: list[nn.Module], fittable: list[int], factory: Any, done: Any, cache_bytes: int
) -> None:
    noises = [n for m in layers for n in m.modules() if isinstance(n, Noise)]

    def fresh(prefix: list[nn.Module]) -> Iterator[Chunk]:
        for n in noises:  # every pass draws the first pass's noise (see the module docstring)
            n.reseed()
        return _through(prefix, iter_chunks("fit", factory))

    chunks_per_pass = 0
    for pos, i in enumerate(fittable):
        m = layers[i]
        # a layer fitted on clean inputs: its pass runs with the regularisers before it off
        with _regularisers_off(layers[:i] if clean_input(m) else []):
            chunks = fresh(layers[:i])
            first = next(chunks, None)  # its size decides whether this pass is kept
            chunks = chain([] if first is None else [first], chunks)
            if (
                cache_bytes > 0
                and chunks_per_pass
                and first is not None
                and not any(clean_input(layers[j]) for j in fittable[pos:])
                and first[0].numel() * first[0].element_size() * chunks_per_pass <= cache_bytes
            ):
                kept = list(chunks)
                rest = [j - i for j in fittable[pos:]]
                _fit_in_memory(layers[i:], rest, kept, lambda j, m, i=i: done(j + i, m))
                return
            counted = _counting(chunks)
            _fit_layer(m, counted)
        chunks_per_pass = counted.count
        done(i, m)


class _counting:
    """An iterator of chunks that counts them."""

    def __init__(self, chunks: Iterator[Chunk]) -> None:
        self.chunks, self.count = chunks, 0

    def __iter__(self) -> Iterator[Chunk]:
        for chunk in self.chunks:
            self.count += 1
            yield chunk


def _through(prefix: list[nn.Module], chunks: Iterable[Chunk]) -> Iterator[Chunk]:
    """The chunks run through the (fitted) layers of ``prefix``, one at a time."""
    for x, s in chunks:
        x, s = _check_chunk(x, s)
        yield run_layers(prefix, x, s)


def run_layers(layers: Sequence[nn.Module], x: Tensor, starts: Tensor | None = None) -> Chunk:
    """``x`` through ``layers`` in order, episode starts carried along (`_apply`), with the
    receptive-field shortcuts: whole fitted levels run in image layout
    (`torch_sfa.layers.field_levels`); else a regular Switchboard and the fitted shared SFA
    after it run as one strided convolution (`Switchboard.project`, `can_project`), and a
    projection before JoinFields gives rows. The results equal the layer-by-layer ones up to float
    rounding; `HierarchicalSFA`'s forward and a stream's fitted prefix use it."""
    i = 0
    while i < len(layers):
        levels = match_levels(layers, i, x.dtype) if isinstance(x, Tensor) else []
        if levels:  # whole levels in image layout; a level keeps the episode starts
            x, i = run_levels(levels, x), levels[-1].end
            continue
        layer, after = layers[i], layers[i + 1] if i + 1 < len(layers) else None
        if can_project(layer, after, x):
            x = layer.project(layer.check_input(x), after)
            starts = None if starts is None else layer.transform_starts(starts)
            i += 2
            continue
        if rows_before_join(layer, after):
            x = layer.forward_rows(x)
        else:
            x, starts = _apply(layer, x, starts)
        i += 1
    return x, starts


def _fit_layer(m: nn.Module, chunks: Iterable[Chunk]) -> None:
    """The fit contract of `is_fittable`: reset, one partial_fit per chunk, finalize."""
    m.reset()
    for x, s in chunks:
        m.partial_fit(x, s)
    m.finalize()
