"""The fit contract shared by all layers: validation, chunk streams, lazy buffers."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import torch
from torch import Tensor, nn

SUPPORTED_DTYPES = (torch.float32, torch.float64)

Chunk = tuple[Tensor, Tensor | None]


class NotFittedError(ValueError, AttributeError):
    """Raised when a layer that needs fitting is used before `fit`/`finalize`."""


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
    if finite and not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name}: data contains NaN or inf (shape {tuple(x.shape)})")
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


def as_sequences(x: Tensor, starts: Tensor | None) -> tuple[Tensor, Tensor | None]:
    """Flatten leading dims: (..., T, D) -> (N, T, D) independent sequences."""
    x3 = x.reshape(-1, x.shape[-2], x.shape[-1])
    s3 = None if starts is None else starts.reshape(-1, x.shape[-2])
    return x3, s3


def iter_chunks(name: str, data: Any, episode_starts: Any = None) -> Iterator[Chunk]:
    """Yield (chunk, starts) pairs from a tensor, a list of chunks or a stream factory.

    Chunks may be tensors or (tensor, episode_starts) tuples. `episode_starts` given here
    must match `data`: a tensor for a tensor, a list of the same length for a list.
    Raises ValueError on an empty stream.
    """
    if isinstance(data, Tensor):
        yield data, episode_starts
        return
    if callable(data) and not isinstance(data, (list, tuple)):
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


class FitLayer(nn.Module):
    """Base class of layers fitted from data (the fit contract of DESIGN.md).

    Subclasses implement `_reset_stats`, `_accumulate(x (N, T, D), starts (N, T) | None)`
    and `_solve()`, and list their fitted buffers in `_fitted` (the first one is the
    (D,) `mean`, which defines the input width). Buffers start empty and take their shape
    from the data (lazy width), or from a loaded state_dict.
    """

    _fitted: tuple[str, ...] = ("mean",)
    #: minimal time steps per chunk in partial_fit
    _min_time: int = 1

    def __init__(self) -> None:
        super().__init__()
        for name in self._fitted:
            self.register_buffer(name, torch.empty(0, dtype=torch.float64))
        self._stats: dict[str, Any] | None = None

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
        for name in self._fitted:
            old = getattr(self, name)
            setattr(self, name, torch.empty(0, dtype=old.dtype, device=old.device))
        self._stats = None
        return self

    # -- fitting -----------------------------------------------------------------
    def partial_fit(self, chunk: Tensor, episode_starts: Tensor | None = None) -> FitLayer:
        """Accumulate sufficient statistics of one chunk (..., T, D)."""
        name = type(self).__name__
        x = check_data(name, chunk, min_time=self._min_time)
        starts = check_starts(name, episode_starts, x)
        if self._stats is not None and self._stats["width"] != x.shape[-1]:
            raise ValueError(
                f"{name}: chunk width changed: expected {self._stats['width']} features "
                f"(dim -1) as in earlier chunks, got {x.shape[-1]}"
            )
        with torch.no_grad():
            if self._stats is None:
                self._stats = {"width": x.shape[-1]}
            self._accumulate(*as_sequences(x, starts))
        return self

    def finalize(self) -> FitLayer:
        """Solve from the accumulated statistics; frees them. Returns self."""
        if self._stats is None:
            raise ValueError(
                f"{type(self).__name__}: nothing to finalize: no data was given to partial_fit"
            )
        with torch.no_grad():
            self._solve()
        self._stats = None
        return self

    stop_training = finalize  # MDP spelling

    def fit(self, data: Any, episode_starts: Any = None) -> FitLayer:
        """Reset, accumulate every chunk of `data`, then solve."""
        self._stats = None
        for x, s in iter_chunks(type(self).__name__ + ".fit", data, episode_starts):
            self.partial_fit(x, s)
        return self.finalize()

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

    # -- lazy buffers in state_dict --------------------------------------------------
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
        fitted = self.is_fitted
        for name in self._fitted:
            key = prefix + name
            if key not in state_dict:
                continue
            new, old = state_dict[key], getattr(self, name)
            if new.shape == old.shape:
                continue
            if fitted:
                raise ValueError(
                    f"{type(self).__name__}: cannot load state_dict: '{key}' has shape "
                    f"{tuple(new.shape)}, this fitted layer expects {tuple(old.shape)}; "
                    "load into a fresh (unfitted) layer or call reset() first"
                )
            setattr(self, name, torch.empty(new.shape, dtype=old.dtype, device=old.device))
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
        )

    def extra_repr(self) -> str:
        width = self.in_features
        return f"in_features={width}" if width is not None else "unfitted"


class Moments:
    """Float64 count, sum and scatter of shifted samples (the first chunk's mean).

    `matmul_dtype` is the dtype of the chunk product X^T X; float64 is exact to rounding,
    float32 is ~2x faster on CPU (the sum over chunks is still float64).
    """

    def __init__(self, matmul_dtype: torch.dtype = torch.float64) -> None:
        self.matmul_dtype = matmul_dtype
        self.n = 0
        self.shift: Tensor | None = None
        self.sum: Tensor | None = None
        self.scatter: Tensor | None = None

    def set_shift(self, x2: Tensor) -> None:
        """Use the mean of x2 (M, D) as the shift (called with the first chunk)."""
        self.shift = x2.sum(0, dtype=torch.float64) / x2.shape[0]
        self.sum = torch.zeros_like(self.shift)
        self.scatter = torch.zeros(x2.shape[1], x2.shape[1], dtype=torch.float64, device=x2.device)

    def shifted(self, x2: Tensor) -> Tensor:
        """x2 (M, D) minus the shift, in matmul_dtype (the shift is set on first use)."""
        if self.shift is None:
            self.set_shift(x2)
        shift = self.shift.to(self.matmul_dtype)
        if x2.dtype != self.matmul_dtype:
            return x2.to(self.matmul_dtype).sub_(shift)  # one copy, not two
        return x2 - shift

    def add(self, xs: Tensor) -> None:
        """Add already shifted samples xs (M, D)."""
        self.n += xs.shape[0]
        self.sum += xs.sum(0, dtype=torch.float64)
        self.scatter += (xs.T @ xs).to(torch.float64)

    def mean_cov(self) -> tuple[Tensor, Tensor]:
        """(mean, covariance with ddof=0), float64."""
        m = self.sum / self.n
        cov = self.scatter / self.n - torch.outer(m, m)
        return self.shift + m, (cov + cov.T) * 0.5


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
        check_out_features(type(self).__name__, out_features)
        self.out_features = out_features
        self.clip = clip
        self.rank_tol = rank_tol
        self._projector: tuple[tuple, Projector] | None = None  # see _project

    def _project(self, x: Tensor) -> Tensor:
        """(x - mean) @ projection in x's dtype, with the cast projection and bias cached
        until the buffers change (a rollout calls this thousands of times per second)."""
        mean, proj = self.mean, self.projection
        cached = self._projector
        key = (x.dtype, mean._version, proj._version)
        if (
            cached is None
            or cached[0] != key
            or cached[1].mean_src is not mean
            or cached[1].src is not proj
        ):
            cached = self._projector = (key, Projector(mean, proj, x.dtype))
        return cached[1](x)

    def forward(self, x: Tensor) -> Tensor:
        x = self._check_forward(x)
        return self._project(x)

    def extra_repr(self) -> str:
        return f"out_features={self.out_features}, {super().extra_repr()}"


def whitener(cov: Tensor, rank_tol: float, name: str) -> tuple[Tensor, Tensor, int]:
    """Eigen-decompose cov; return (eigvecs, eigvals) of the kept directions, descending,
    and the number of dropped directions (eigenvalue <= rank_tol * largest)."""
    evals, evecs = torch.linalg.eigh(cov)
    top = evals[-1]
    if not bool(torch.isfinite(top)) or top <= 0:
        raise ValueError(f"{name}: the input is constant (zero covariance); nothing to fit")
    keep = evals > rank_tol * top
    vals, vecs = evals[keep].flip(0), evecs[:, keep].flip(1)
    return vecs, vals, int(cov.shape[0] - vals.numel())


def check_out_features(name: str, out_features: int | None) -> None:
    """Constructor check shared by the layers that reduce dimension."""
    if out_features is not None and (isinstance(out_features, bool) or out_features < 1):
        raise ValueError(f"{name}: out_features must be an int >= 1 or None, got {out_features}")


def output_count(
    name: str, out_features: int | None, rank: int, deficit: int, width: int, clip: bool
) -> int:
    """How many outputs to keep: out_features, all usable directions when None, and at most
    the usable rank when ``clip`` (otherwise asking for more is a clear error)."""
    if out_features is None:
        return rank
    if out_features <= rank:
        return out_features
    if clip:
        return rank
    raise ValueError(
        f"{name}: out_features={out_features} exceeds the usable rank {rank} of the input "
        f"({deficit} of {width} directions are (near) constant); add torch_sfa.Noise "
        f"before it, ask for fewer features, or pass clip=True to keep at most {rank}"
    )


def fix_signs(projection: Tensor) -> Tensor:
    """Flip columns so each column's largest-magnitude coefficient is positive."""
    idx = projection.abs().argmax(0, keepdim=True)
    sign = torch.sign(projection.gather(0, idx))
    sign[sign == 0] = 1
    return projection * sign


class Projector:
    """(x - mean) @ projection in one dtype, folding the mean into a bias when safe."""

    def __init__(self, mean: Tensor, projection: Tensor, dtype: torch.dtype) -> None:
        self.mean_src, self.src = mean, projection  # the buffers this was made from
        self.p = projection.to(dtype)
        self.p_t = self.p.T.contiguous()
        self.fold = dtype == torch.float64 or _fold_is_safe(mean, projection)
        self.bias = -(mean.to(projection.dtype) @ projection).to(dtype)
        self.bias_col = self.bias[:, None]
        self.mean = mean.to(dtype)

    def __call__(self, x: Tensor) -> Tensor:
        lead = x.shape[:-1]
        x2 = x.reshape(-1, x.shape[-1])
        if not self.fold:
            y = (x2 - self.mean) @ self.p
        elif x2.shape[0] > 1 and x2.stride(0) == 1:
            # feature-major input (e.g. from PolynomialExpansion): stay feature-major
            y = torch.addmm(self.bias_col, self.p_t, x2.T).T
        else:
            y = torch.addmm(self.bias, x2, self.p)
        return y.reshape(*lead, self.p.shape[1])


def _fold_is_safe(mean: Tensor, projection: Tensor) -> bool:
    # x @ P - mean @ P loses float32 precision when |mean| @ |P| >> 1 (e.g. pixels 0..255).
    return bool((mean.abs().to(projection.dtype) @ projection.abs()).max() < 100.0)
