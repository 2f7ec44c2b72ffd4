"""The data side of the fit contract: tensor checks, episode starts and chunk streams.

Every layer and `torch_sfa.fit` read their input through these, so a bad tensor gets the
same clear error (naming the caller) wherever it enters.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import torch
from torch import Tensor

SUPPORTED_DTYPES = (torch.float32, torch.float64)

#: one chunk of a stream: data (..., T, D) and its episode starts (..., T) or None
Chunk = tuple[Tensor, Tensor | None]


def check_float(name: str, x: Any) -> Tensor:
    """Reject anything but a float32/float64 tensor (the stateless layers' forward check)."""
    if not isinstance(x, Tensor) or x.dtype not in SUPPORTED_DTYPES:
        raise TypeError(
            f"{name}: expects a float32/float64 tensor, got {type(x)} {getattr(x, 'dtype', '')}"
        )
    return x


def check_data(name: str, x: Any, *, min_time: int = 1, finite: bool = True) -> Tensor:
    """Validate a (..., T, D) float32/float64 tensor; raise an error naming `name`."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor of shape (..., T, D), got {type(x)}")
    if x.dtype not in SUPPORTED_DTYPES:
        raise TypeError(
            f"{name}: supports float32 and float64 data, got {x.dtype}; "
            "convert with .float() or .double()"
        )
    if x.ndim < 2:
        raise ValueError(
            f"{name}: expected a tensor of shape (..., T, D) (time dim -2, features dim -1), "
            f"got {x.ndim}-D shape {tuple(x.shape)}; use x[:, None] for a single feature"
        )
    if x.shape[-2] < min_time:
        raise ValueError(
            f"{name}: expected at least {min_time} time steps (dim -2), got shape {tuple(x.shape)}"
        )
    if x.shape[-1] == 0:
        raise ValueError(f"{name}: expected at least 1 feature (dim -1), got {tuple(x.shape)}")
    check_nonempty(name, x)
    if finite and not is_finite(x):
        raise ValueError(f"{name}: data contains NaN or inf (shape {tuple(x.shape)})")
    return x


def is_finite(x: Tensor) -> bool:
    """Whether every element of x is finite. A NaN or inf makes the sum non-finite, so a
    finite sum proves it in one cheap reduction (~30x faster than isfinite(x).all() on
    large chunks); only a non-finite sum (bad data, or an overflow) takes the exact test."""
    return bool(torch.isfinite(x.sum())) or bool(torch.isfinite(x).all())


def check_nonempty(name: str, x: Tensor) -> Tensor:
    """Refuse a tensor with no samples (a leading dim of 0, e.g. an empty batch (0, T, D)):
    there is nothing to fit, and the solvers would fail obscurely."""
    if x.numel() == 0:
        raise ValueError(
            f"{name}: got an empty batch: shape {tuple(x.shape)} holds no samples "
            "(a leading dim is 0)"
        )
    return x


def check_starts(name: str, starts: Any, x: Tensor) -> Tensor | None:
    """Validate episode starts: a bool tensor of shape x.shape[:-1] (or None)."""
    if starts is None:
        return None
    if not isinstance(starts, Tensor) or starts.dtype != torch.bool:
        raise TypeError(f"{name}: episode_starts must be a bool tensor, got {_describe(starts)}")
    if tuple(starts.shape) != tuple(x.shape[:-1]):
        raise ValueError(
            f"{name}: episode_starts must have shape {tuple(x.shape[:-1])} (data shape without "
            f"the feature dim), got {tuple(starts.shape)}"
        )
    return starts.to(x.device)


def _describe(v: Any) -> str:
    return f"{v.dtype} tensor" if isinstance(v, Tensor) else str(type(v))


def as_sequences(x: Tensor, starts: Tensor | None) -> Chunk:
    """Flatten leading dims: (..., T, D) -> (N, T, D) independent sequences."""
    x3 = x.reshape(-1, x.shape[-2], x.shape[-1])
    s3 = None if starts is None else starts.reshape(-1, x.shape[-2])
    return x3, s3


def is_stream_factory(data: Any) -> bool:
    """True for a callable that returns a fresh iterable of chunks (not a tensor or list)."""
    return callable(data) and not isinstance(data, (Tensor, list, tuple))


def iter_chunks(name: str, data: Any, episode_starts: Any = None) -> Iterator[Chunk]:
    """Yield (chunk, starts) pairs from a tensor, a list of chunks or a stream factory.

    Chunks may be tensors or (tensor, episode_starts) tuples. `episode_starts` given here
    must match `data`: a tensor for a tensor, a list of the same length for a list.
    Raises ValueError on an empty stream.
    """
    if isinstance(data, Tensor):
        yield data, episode_starts
        return
    if is_stream_factory(data):
        if episode_starts is not None:
            raise ValueError(
                f"{name}: with a stream factory, episode_starts must travel with the chunks "
                "as (tensor, starts) tuples"
            )
        stream: Iterable[Any] = data()
        starts_list: list[Any] | None = None
    elif isinstance(data, (list, tuple)):
        stream = data
        if episode_starts is not None and (
            not isinstance(episode_starts, (list, tuple)) or len(episode_starts) != len(data)
        ):
            raise ValueError(
                f"{name}: episode_starts for a list of {len(data)} chunks must be a list of "
                f"{len(data)} bool tensors, got {_describe(episode_starts)}"
            )
        starts_list = None if episode_starts is None else list(episode_starts)
    else:
        raise TypeError(
            f"{name}: data must be a tensor, a list of tensors or a callable returning an "
            f"iterable of chunks, got {type(data)}"
        )
    empty = True
    for i, item in enumerate(stream):
        empty = False
        if isinstance(item, (tuple, list)):
            if len(item) != 2:
                raise ValueError(
                    f"{name}: a chunk must be a tensor or a (tensor, episode_starts) pair, "
                    f"got a sequence of length {len(item)}"
                )
            yield item[0], item[1]
        else:
            yield item, None if starts_list is None else starts_list[i]
    if empty:
        raise ValueError(f"{name}: empty stream: the data yielded no chunks")
