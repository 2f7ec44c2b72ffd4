"""The fit contract: `FitLayer` (partial_fit/finalize, lazy buffers, versioned state_dict),
`ProjectionLayer`, `NotFittedError` and `is_fittable`, the one test `torch_sfa.fit` uses."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from .arguments import check_choice, check_fraction, check_out_features
from .data import SUPPORTED_DTYPES, as_sequences, check_data, check_starts, iter_chunks
from .linalg import Projector

#: the smallest relative eigenvalue kept with float32 chunk products (see `solve_tol`)
FLOAT32_PRODUCT_TOL = 1e-6

#: the methods `torch_sfa.fit` calls on a layer it fits, in this order per layer
FIT_METHODS = ("reset", "partial_fit", "finalize")


def is_fittable(module: Any) -> bool:
    """Whether `torch_sfa.fit` fits this module instead of passing data through it.

    True for an nn.Module with callable ``reset``, ``partial_fit(chunk, episode_starts)``
    and ``finalize``: every `FitLayer`, or a module of your own with that contract. A
    container is not itself fittable; ask each of its `torch_sfa.fitting.leaves`.
    """
    return isinstance(module, nn.Module) and all(
        callable(getattr(module, name, None)) for name in FIT_METHODS
    )


@contextmanager
def fitting_mode() -> Iterator[None]:
    """No autograd and no inference mode: fitted buffers and statistics made here are
    ordinary tensors (inference tensors have no version counter, cannot be saved for
    backward and cannot be updated in place outside inference mode)."""
    with torch.inference_mode(False), torch.no_grad():
        yield


class NotFittedError(ValueError, AttributeError):
    """Raised when a layer that needs fitting is used before `fit`/`finalize`.

    A ValueError and an AttributeError, so ``except ValueError`` catches it as
    scikit-learn's ``NotFittedError`` is caught.
    """


@dataclass
class FitStats:
    """What `partial_fit` has accumulated since the last reset; layers extend it."""

    width: int  # features (dim -1) of the first chunk; later chunks must match


class FitLayer(nn.Module):
    """Base class of layers fitted from data: ``fit``, or ``partial_fit`` per chunk then
    ``finalize`` (MDP's train/stop_training); `torch_sfa.fit` drives it layer by layer.

    Subclasses implement `_start_stats(x)` (their `FitStats` from the first chunk),
    `_accumulate(x (N, T, D), starts (N, T) | None)` and `_solve()`, and list their fitted
    buffers in `_fitted` (the first one is the (D,) `mean`, which defines the input width).
    Buffers start empty and take their shape from the data (lazy width), or from a loaded
    state_dict.
    """

    _fitted: tuple[str, ...] = ("mean",)
    #: minimal time steps per chunk in partial_fit
    _min_time: int = 1
    #: state_dict format, saved by nn.Module as the metadata "version". Version 1 (or no
    #: metadata: state dicts written before torch_sfa set it) has the same keys and shapes.
    _version = 2

    def __init__(self) -> None:
        super().__init__()
        with torch.inference_mode(False):
            for name in self._fitted:
                self.register_buffer(name, torch.empty(0, dtype=torch.float64))
        self._stats: FitStats | None = None

    # -- state -----------------------------------------------------------------
    @property
    def is_fitted(self) -> bool:
        return self.mean.numel() > 0

    @property
    def in_features(self) -> int | None:
        """Input width, known after fitting (or loading a state_dict)."""
        return int(self.mean.shape[0]) if self.is_fitted else None

    def reset(self) -> FitLayer:
        """Forget fitted state and accumulated statistics."""
        with torch.inference_mode(False):
            for name in self._fitted:
                old = getattr(self, name)
                setattr(self, name, torch.empty(0, dtype=old.dtype, device=old.device))
        self._stats = None
        return self

    # -- fitting -----------------------------------------------------------------
    def partial_fit(self, chunk: Tensor, episode_starts: Tensor | None = None) -> FitLayer:
        """Accumulate sufficient statistics of one chunk (..., T, D).

        Fitting works on ordinary tensors even under ``torch.inference_mode()`` (see
        `fitting_mode`), so a layer fitted there serves forwards with autograd later."""
        name = type(self).__name__
        x = check_data(name, chunk, min_time=self._min_time)
        starts = check_starts(name, episode_starts, x)
        if self._stats is not None and self._stats.width != x.shape[-1]:
            raise ValueError(
                f"{name}: chunk width changed: expected {self._stats.width} features "
                f"(dim -1) as in earlier chunks, got {x.shape[-1]}"
            )
        with fitting_mode():
            x3, s3 = as_sequences(x, starts)
            if self._stats is None:
                self._stats = self._start_stats(x3)
            self._accumulate(x3, s3)
        return self

    def finalize(self) -> FitLayer:
        """Solve from the accumulated statistics; frees them. Returns self."""
        if self._stats is None:
            raise ValueError(
                f"{type(self).__name__}: nothing to finalize: no data was given to partial_fit"
            )
        with fitting_mode():
            self._solve()
        self._stats = None
        return self

    stop_training = finalize  # MDP spelling

    def fit(self, data: Any, episode_starts: Any = None) -> FitLayer:
        """Reset, accumulate every chunk of `data`, then solve. If it stops early (an error,
        KeyboardInterrupt) the layer is left unfitted, as `torch_sfa.fit` leaves it."""
        self._stats = None
        try:
            for x, s in iter_chunks(type(self).__name__ + ".fit", data, episode_starts):
                self.partial_fit(x, s)
            return self.finalize()
        except BaseException:
            self.reset()
            raise

    def _start_stats(self, x: Tensor) -> FitStats:
        """Empty statistics for data like the first chunk x (N, T, D)."""
        raise NotImplementedError

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        raise NotImplementedError

    def _solve(self) -> None:
        raise NotImplementedError

    # -- forward helpers -----------------------------------------------------------
    def _check_forward(self, x: Any) -> Tensor:
        name = type(self).__name__
        if not self.is_fitted:
            raise NotFittedError(f"{name}: call fit() (or torch_sfa.fit) before forward")
        if not isinstance(x, Tensor):
            raise TypeError(f"{name}: expected a torch.Tensor, got {type(x)}")
        if x.dtype not in SUPPORTED_DTYPES:
            raise TypeError(f"{name}: supports float32 and float64 input, got {x.dtype}")
        if x.ndim < 1 or x.shape[-1] != self.in_features:
            raise ValueError(
                f"{name}: expected input with {self.in_features} features (dim -1), "
                f"got shape {tuple(x.shape)}"
            )
        return x

    # -- versioned state_dict with lazy buffers ----------------------------------------
    def _upgrade_state_dict(self, state_dict: dict[str, Tensor], prefix: str, version: int) -> None:
        """Rewrite in place this layer's entries of a state_dict saved in format `version`
        (older than `_version`). Formats 1 and 2 agree, so there is nothing to do yet; a
        layer that changes its buffers bumps `_version` and converts the old entries here."""

    def _load_from_state_dict(
        self,
        state_dict: dict[str, Tensor],
        prefix: str,
        local_metadata: dict,
        strict: bool,
        missing_keys: list[str],
        unexpected_keys: list[str],
        error_msgs: list[str],
    ) -> None:
        name = type(self).__name__
        version = local_metadata.get("version") or 1
        if version > self._version:
            raise ValueError(
                f"{name}: cannot load state_dict: '{prefix}' was saved in format version "
                f"{version}, this torch_sfa reads versions up to {self._version}; upgrade it"
            )
        if version < self._version:
            self._upgrade_state_dict(state_dict, prefix, version)
        with torch.inference_mode(False):
            for key, t in self._buffers.items():  # e.g. made by a constructor in inference mode
                if t is not None and t.is_inference():
                    self._buffers[key] = t.clone()  # an ordinary tensor, loadable in place
        fitted = self.is_fitted
        for buf in self._fitted:
            key = prefix + buf
            if key not in state_dict:
                continue
            new, old = state_dict[key], getattr(self, buf)
            if new.shape == old.shape:
                continue
            if fitted:
                raise ValueError(
                    f"{name}: cannot load state_dict: '{key}' has shape "
                    f"{tuple(new.shape)}, this fitted layer expects {tuple(old.shape)}; "
                    "load into a fresh (unfitted) layer or call reset() first"
                )
            with torch.inference_mode(False):
                empty = torch.empty(new.shape, dtype=old.dtype, device=old.device)
            setattr(self, buf, empty)
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
        )
        empty = [buf for buf in self._fitted if getattr(self, buf).numel() == 0]
        if empty and len(empty) < len(self._fitted):
            # a partial state (strict=False with some fitted buffers missing): not fitted
            self.reset()
            error_msgs.append(
                f"{name}: the state_dict under '{prefix}' fits only part of the layer (no "
                f"{', '.join(repr(prefix + b) for b in empty)}); the layer is left unfitted"
            )

    def extra_repr(self) -> str:
        width = self.in_features
        return f"in_features={width}" if width is not None else "unfitted"


class ProjectionLayer(FitLayer):
    """A fitted layer whose forward is ``(x - mean) @ projection``: SFA, Whitening, PCA,
    FastICA. Holds their shared settings: ``out_features`` (an upper bound with
    ``clip=True``, see `output_count`) and the relative eigenvalue threshold ``rank_tol``.
    """

    _fitted: tuple[str, ...] = ("mean", "projection")

    def __init__(
        self, out_features: int | None = None, *, clip: bool = False, rank_tol: float = 1e-10
    ) -> None:
        super().__init__()
        name = type(self).__name__
        self.out_features = check_out_features(name, out_features)
        self.clip = bool(clip)
        self.rank_tol = check_fraction(name, "rank_tol", rank_tol)
        self._projector: tuple[tuple, Tensor, Tensor, Projector] | None = None  # _project

    @property
    def solve_tol(self) -> float:
        """The relative eigenvalue threshold the solve uses: ``rank_tol``, raised to
        ``FLOAT32_PRODUCT_TOL`` with float32 chunk products, whose rounding (~1e-7 of the
        largest eigenvalue) would otherwise pass for directions (e.g. fewer samples than
        features: the null space comes out at ~1e-7, not 0, and whitening blows it up)."""
        if getattr(self, "matmul_dtype", torch.float64) == torch.float32:
            return max(self.rank_tol, FLOAT32_PRODUCT_TOL)
        return self.rank_tol

    def _use_products(self, matmul_dtype: torch.dtype, deficit_shape: tuple[int, ...] = ()) -> None:
        """Set ``matmul_dtype`` (the dtype of the chunk products, see `Moments`) and register
        the ``rank_deficit`` buffer: the settings SFA, FieldSFA and Whitening share."""
        name = type(self).__name__
        self.matmul_dtype = check_choice(name, "matmul_dtype", matmul_dtype, SUPPORTED_DTYPES)
        self.register_buffer("rank_deficit", torch.zeros(deficit_shape, dtype=torch.long))

    def _project(self, x: Tensor, rows: bool = False) -> Tensor:
        """(x - mean) @ projection in x's dtype, with the cast projection and bias cached
        until the buffers change (a rollout calls this thousands of times per second);
        ``rows``: a row-major result (see `Projector`)."""
        mean, proj = self.mean, self.projection
        cached = self._projector
        try:
            key = (x.dtype, mean._version, proj._version)
        except RuntimeError:  # inference tensors (assigned by hand) have no version counter
            key = (x.dtype, -1, -1)
        if cached is None or cached[0] != key or cached[1] is not mean or cached[2] is not proj:
            # built outside inference mode, from ordinary tensors, so the cache serves both
            # inference-mode forwards and forwards with autograd
            with fitting_mode():
                plain = [t.clone() if t.is_inference() else t for t in (mean, proj)]
                projector = Projector(plain[0], plain[1], x.dtype)
            cached = self._projector = (key, mean, proj, projector)
        return cached[3](x, rows)

    def forward(self, x: Tensor) -> Tensor:
        x = self._check_forward(x)
        return self._project(x)

    def forward_rows(self, x: Tensor) -> Tensor:
        """``forward`` with a row-major (contiguous) result whatever x's layout."""
        return self._project(self._check_forward(x), rows=True)

    def extra_repr(self) -> str:
        return f"out_features={self.out_features}, {super().extra_repr()}"
