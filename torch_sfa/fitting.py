"""fit(module, data): layer-by-layer fitting of an nn.Sequential, like an MDP Flow."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import torch
from torch import Tensor, nn

from .layers.base import is_fittable
from .layers.data import Chunk, is_stream_factory, iter_chunks


def leaves(module: nn.Module) -> list[nn.Module]:
    """The layers of a (nested) nn.Sequential in order; any other module is one leaf."""
    if isinstance(module, nn.Sequential):
        return [leaf for child in module for leaf in leaves(child)]
    return [module]


def _apply(m: nn.Module, x: Tensor, starts: Tensor | None) -> Chunk:
    """Run one layer on a chunk and carry the episode starts onto its time axis."""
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
) -> nn.Module:
    """Fit `module` (an nn.Sequential, possibly nested, or a single layer) layer by layer.

    Layer i is fitted on the output of layers < i in training mode (so Noise acts): each
    layer for which `is_fittable` holds gets ``reset()``, ``partial_fit(chunk, starts)``
    per chunk and ``finalize()``; the others pass data through. `data` is a tensor
    (B, T, D) or (T, D), a list of chunks, or a callable returning a fresh iterable of
    chunks; a chunk is a tensor or a (tensor, episode_starts) pair. In-memory data is
    propagated once (each chunk is replaced by the current layer's output); a stream is
    re-run through the fitted prefix for every fittable layer, so memory stays one chunk
    plus statistics. Runs under no_grad; returns the module in eval mode.
    ``on_layer(i, layer)`` is called after each fittable layer is fitted (e.g. to count
    layers in a progress bar); ``i`` is the layer's index among the leaves.
    """
    layers = leaves(module)
    fittable = [i for i, m in enumerate(layers) if is_fittable(m)]
    module.train()
    with torch.no_grad():
        if is_stream_factory(data):
            if episode_starts is not None:
                raise ValueError(
                    "fit: with a stream factory, episode_starts must travel with the chunks "
                    "as (tensor, starts) tuples"
                )
            _fit_stream(layers, fittable, data, on_layer)
        else:
            chunks = list(iter_chunks("fit", data, episode_starts))
            _fit_in_memory(layers, fittable, chunks, on_layer)
    return module.eval()


def _fit_in_memory(
    layers: list[nn.Module], fittable: list[int], chunks: list[Chunk], on_layer: Any
) -> None:
    last = fittable[-1] if fittable else -1
    for i, m in enumerate(layers[: last + 1]):
        if i in fittable:
            _fit_layer(m, chunks)
            if on_layer is not None:
                on_layer(i, m)
        if i < last:
            for j, (x, s) in enumerate(chunks):
                chunks[j] = _apply(m, x, s)  # drop our reference to the input chunk


def _fit_stream(layers: list[nn.Module], fittable: list[int], factory: Any, on_layer: Any) -> None:
    for i in fittable:
        m = layers[i]
        _fit_layer(m, _through(layers[:i], iter_chunks("fit", factory)))
        if on_layer is not None:
            on_layer(i, m)


def _through(prefix: list[nn.Module], chunks: Iterable[Chunk]) -> Iterator[Chunk]:
    """The chunks run through the (fitted) layers of ``prefix``, one at a time."""
    for x, s in chunks:
        for prev in prefix:
            x, s = _apply(prev, x, s)
        yield x, s


def _fit_layer(m: nn.Module, chunks: Iterable[Chunk]) -> None:
    """The fit contract of `is_fittable`: reset, one partial_fit per chunk, finalize."""
    m.reset()
    for x, s in chunks:
        m.partial_fit(x, s)
    m.finalize()
