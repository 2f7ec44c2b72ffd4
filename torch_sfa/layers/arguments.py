"""Constructor-argument checks: each raises `ArgumentError(owner, name, value, why)`.

Layers and stack factories call them with their own name and argument names, so a caller
(e.g. the experiment config) can map ``err.name`` to its key without parsing the message.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from numbers import Integral, Real
from typing import Any, TypeVar

import torch

from ..errors import ArgumentError

T = TypeVar("T")


def _is_int(value: Any) -> bool:
    return isinstance(value, Integral) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def check_int(owner: str, name: str, value: Any, *, low: int = 1) -> int:
    """An int >= low (bools are refused)."""
    if not _is_int(value) or value < low:
        raise ArgumentError(owner, name, value, f"must be an int >= {low}")
    return int(value)


def check_out_features(owner: str, value: Any, name: str = "out_features") -> int | None:
    """An output width: an int >= 1, or None for all usable directions."""
    if value is not None and (not _is_int(value) or value < 1):
        raise ArgumentError(owner, name, value, "must be an int >= 1 or None")
    return None if value is None else int(value)


def check_nonnegative(owner: str, name: str, value: Any) -> float:
    """A finite real >= 0 (a noise std); inf and nan are refused."""
    if not _is_real(value) or not math.isfinite(value) or value < 0:
        raise ArgumentError(owner, name, value, "must be a finite number >= 0")
    return float(value)


def check_positive(owner: str, name: str, value: Any) -> float:
    """A finite real > 0 (a tolerance)."""
    if not _is_real(value) or not math.isfinite(value) or value <= 0:
        raise ArgumentError(owner, name, value, "must be a finite number > 0")
    return float(value)


def check_fraction(owner: str, name: str, value: Any) -> float:
    """A real in [0, 1) (a relative eigenvalue threshold)."""
    if not _is_real(value) or not 0 <= value < 1:
        raise ArgumentError(owner, name, value, "must be a number in [0, 1)")
    return float(value)


def check_choice(owner: str, name: str, value: Any, choices: Collection[T]) -> T:
    """One of ``choices`` (compared with ==; a bool is never taken for an int choice)."""
    if isinstance(value, bool) or value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        raise ArgumentError(owner, name, value, f"must be one of {listed}")
    return value


def check_seed(owner: str, name: str, value: Any) -> int | None:
    """A seed: an int, or None (fresh entropy or the global RNG, as the owner documents)."""
    if value is not None and not _is_int(value):
        raise ArgumentError(owner, name, value, "must be an int or None")
    return None if value is None else int(value)


def check_half_life(owner: str, name: str, value: Any) -> float:
    """A forgetting half-life in frames: a real > 0, or inf (never forget)."""
    if not _is_real(value) or math.isnan(value) or value <= 0:
        raise ArgumentError(owner, name, value, "must be a number > 0 (inf: never forget)")
    return float(value)


#: the chunk-product dtypes a factory takes by name (config values are strings)
MATMUL_DTYPES = {"float32": torch.float32, "float64": torch.float64}


def check_matmul_dtype(owner: str, name: str, value: Any) -> torch.dtype:
    """A layer's chunk-product dtype, given as ``"float32"`` / ``"float64"`` or the torch
    dtype itself."""
    for key, dtype in MATMUL_DTYPES.items():
        if value is dtype or (isinstance(value, str) and value == key):
            return dtype
    raise ArgumentError(owner, name, value, "must be float32 or float64")


def check_lags(owner: str, value: Any, name: str = "lags") -> tuple[int, ...]:
    """Distinct ints >= 2 (lag 1 is SFA's own difference), as a sorted tuple."""
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ArgumentError(owner, name, value, "must be a sequence of ints >= 2")
    if not all(_is_int(v) and v >= 2 for v in value) or len(set(value)) != len(value):
        raise ArgumentError(owner, name, value, "must be distinct ints >= 2")
    return tuple(sorted(int(v) for v in value))


def check_lag_outputs(
    owner: str, value: Any, lags: Sequence[int], name: str = "lag_outputs"
) -> int | None:
    """How many slowest outputs the tie-breaking lags rotate: an int >= 2 (one output has
    nothing to rotate with), or None for all; given without lags it would do nothing."""
    if value is None:
        return None
    if not _is_int(value) or value < 2:
        raise ArgumentError(owner, name, value, "must be an int >= 2 or None")
    if not lags:
        raise ArgumentError(owner, name, value, "needs lags: without them nothing is rotated")
    return int(value)
