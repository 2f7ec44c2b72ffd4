"""Hierarchical SFA (Wiskott & Sejnowski 2002; Franzius, Sprekeler & Wiskott 2007): the
standard network for frames too large for flat SFA, `hsfa_stack`, and its plan.

A level cuts its input grid into overlapping receptive fields (`Switchboard`) and runs
the thesis block Noise -> SFA -> Noise -> PolynomialExpansion -> SFA in every field with
one set of weights for all fields (``weights``: a plain `SFA` on the pooled fields, MDP's
``CloneLayer``; or `FieldSFA` with each field's own mean, or separate weights per field);
`JoinFields` makes the fields' outputs the grid of the next level. Levels
are added until the grid has at most ``top_grid`` cells per side; a flat thesis stack on
the last grid gives the ``out_features`` slow features. The plan (`hsfa_plan`) is a pure
function of the image shape and the settings, so benchmarks can build the same network
elsewhere (MDP's hinet).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from .errors import ArgumentError
from .fitting import run_layers
from .layers import SFA, FieldSFA, JoinFields, Noise, PolynomialExpansion, Switchboard
from .layers.arguments import (
    check_int,
    check_lag_outputs,
    check_lags,
    check_matmul_dtype,
    check_nonnegative,
    check_positive,
    check_seed,
)
from .layers.base import ProjectionLayer
from .layers.fields import field_offsets


@dataclass(frozen=True)
class HsfaLevel:
    """One level: ``field`` x ``field`` cells of ``in_grid`` spaced at most ``stride``,
    reduced to ``reduce`` linear slow features, expanded, then ``out`` slow features."""

    in_grid: tuple[int, int, int]
    field: tuple[int, int]
    stride: int
    reduce: int
    out: int

    @property
    def out_grid(self) -> tuple[int, int, int]:
        (h, w, _), (fh, fw), s = self.in_grid, self.field, self.stride
        return (len(field_offsets(h, fh, s)), len(field_offsets(w, fw, s)), self.out)


#: (reduce, out) slow features per field at level 1, then at level 2 and above
LEVEL_FEATURES: tuple[tuple[int, int], ...] = ((8, 16), (16, 32))


def _features_of(owner: str, features: Sequence[Sequence[int]]) -> list[tuple[int, int]]:
    out = []
    for pair in features:
        pair = tuple(pair)
        if len(pair) != 2:
            raise ArgumentError(owner, "features", features, "must be [reduce, out] pairs")
        out.append((check_int(owner, "features", pair[0]), check_int(owner, "features", pair[1])))
    if not out:
        raise ArgumentError(owner, "features", features, "must hold at least one pair")
    return out


#: level-1 fields span about this fraction of the image's shorter side (at least MIN_FIELD)
FIELD_FRACTION = 0.1
MIN_FIELD = 10


def default_field(image_shape: Sequence[int]) -> tuple[int, int]:
    """Level-1 (field, stride) for ``(H, W[, C])`` frames: about a tenth of the shorter
    side, at least 10 pixels, at half the field. An object then crosses a field in about
    the same number of frames at any resolution: with 10-pixel fields at 200x200 the
    moving ball passes a field in a few frames, is a fast signal there, and the
    hierarchy loses it (docs/results.md). Where those fields do not tile the frame, the
    next larger field (up to 1.5x) whose half-stride tiles both sides is taken, so the
    level runs as a convolution (84x84: 12 at 6); else the first choice (irregular
    fields, gathered)."""
    side = min(image_shape[0], image_shape[1])
    first = max(MIN_FIELD, round(side * FIELD_FRACTION))
    for field in range(first, min(side, first + first // 2) + 1):
        stride = max(1, field // 2)
        if all((n - field) % stride == 0 for n in image_shape[:2]):
            return field, stride
    return first, max(1, first // 2)


def hsfa_plan(
    image_shape: Sequence[int],
    *,
    field: int | None = None,
    stride: int | None = None,
    level_field: int = 3,
    level_stride: int = 2,
    features: Sequence[Sequence[int]] = LEVEL_FEATURES,
    top_grid: int = 4,
) -> list[HsfaLevel]:
    """The levels of `hsfa_stack` for frames of ``image_shape`` ((H, W) or (H, W, C)).

    Level 1: ``field``-pixel fields at ``stride`` (None: `default_field`; a given field
    alone: stride field // 2); higher levels: ``level_field`` cells at ``level_stride``,
    until both sides of the grid are <= ``top_grid``. Level i gets the
    (reduce, out) pair ``features[i]`` (the last pair repeats). Each level shrinks the grid
    by about the stride, so the number of levels grows with log(image side) and the fit
    cost about with the pixel count (docs/results.md). A side no larger than the field
    gets a single field.
    """
    owner = "hsfa_stack"
    shape = tuple(image_shape)
    grid = (*shape, 1) if len(shape) == 2 else shape
    if len(grid) != 3 or not all(isinstance(v, int) and v >= 1 for v in grid):
        raise ArgumentError(owner, "image_shape", image_shape, "must be (H, W) or (H, W, C)")
    dims = _features_of(owner, features)
    top_grid = check_int(owner, "top_grid", top_grid)
    if field is None:
        f, half = default_field(grid)
    else:
        f = check_int(owner, "field", field)
        half = max(1, f // 2)
    s = half if stride is None else check_int(owner, "stride", stride)
    level_field = check_int(owner, "level_field", level_field)
    level_stride = check_int(owner, "level_stride", level_stride)
    levels: list[HsfaLevel] = []
    while True:
        reduce, out = dims[min(len(levels), len(dims) - 1)]
        size = (min(f, grid[0]), min(f, grid[1]))
        level = HsfaLevel(grid, size, s, reduce, out)  # type: ignore[arg-type]
        levels.append(level)
        grid = level.out_grid
        if max(grid[0], grid[1]) <= top_grid:
            return levels
        f, s = level_field, level_stride


#: layers that act on each frame alone (so frames can be processed in blocks)
_PER_FRAME = (Noise, Switchboard, JoinFields, ProjectionLayer, PolynomialExpansion, nn.Hardtanh)


#: ``hsfa_stack``'s ``weights``: the field SFAs' kinds
FIELD_WEIGHTS = ("pooled", "field_means", "separate")


class HierarchicalSFA(nn.Sequential):
    """An nn.Sequential whose forward runs every fitted level (Switchboard, weight-shared
    SFA, expansion, weight-shared SFA, JoinFields; FieldSFA(shared) or pooled SFA) in
    image layout, its data an (N, K, rows, cols) batch from the frames to the top
    (`torch_sfa.layers.field_levels`: convolutions and channel products, the fields never
    materialized). Same outputs up to float rounding;
    `torch_sfa.fit` fits the layers one by one as in any nn.Sequential (so the statistics
    still see every field), and the state_dict is an nn.Sequential's.

    In eval mode, when every layer acts on each frame alone, a batch is run in blocks of
    about ``block_values`` input values (512 frames of 100x100, 128 of 200x200), so a
    level's convolution inputs and outputs stay in the CPU caches."""

    block_values = 512 * 100 * 100

    def forward(self, x: Tensor) -> Tensor:
        frames = x.numel() // max(1, x.shape[-1]) if isinstance(x, Tensor) and x.ndim else 0
        block = max(1, self.block_values // max(1, x.shape[-1])) if frames else 1
        if self.training or frames <= block or not self._per_frame():
            return self._forward(x)
        flat = x.reshape(-1, x.shape[-1])
        blocks = [self._forward(b) for b in flat.split(block)]
        y = torch.cat(blocks, 0)
        return y.reshape(*x.shape[:-1], y.shape[-1])

    def _per_frame(self) -> bool:
        return all(isinstance(m, _PER_FRAME) for m in self)

    def _forward(self, x: Tensor) -> Tensor:
        return run_layers(list(self), x)[0]


def hsfa_stack(
    image_shape: Sequence[int],
    *,
    seed: int | None = None,
    out_features: int = 32,
    field: int | None = None,
    stride: int | None = None,
    level_field: int = 3,
    level_stride: int = 2,
    features: Sequence[Sequence[int]] = LEVEL_FEATURES,
    top_grid: int = 4,
    top_layers: int = 3,
    degree: int = 2,
    input_noise_std: float = 0.0,
    noise_std: float = 0.0,
    top_noise_std: float | None = None,
    cutoff: float | None = 4.0,
    weights: str = "pooled",
    channels_first: bool = False,
    matmul_dtype: str = "float32",
    top_lags: Sequence[int] = (),
    top_lag_outputs: int | None = None,
) -> HierarchicalSFA:
    """The hierarchical SFA network for flat ``(..., T, H*W*C)`` frames of ``image_shape``
    ((H, W), or (H, W, C); ``channels_first=True``: (C, H, W), as a time frame gives):
    the levels of `hsfa_plan`, each Noise -> Switchboard -> SFA(reduce) -> Cut -> Noise
    -> PolynomialExpansion(degree) -> SFA(out) -> Cut -> JoinFields, then a flat top
    Noise -> SFA(out_features) -> [Cut -> Noise -> PolynomialExpansion -> SFA(out_features)]
    x (top_layers - 1), giving ``(..., T, out_features)``. Level-1 fields default to about
    a tenth of the image side (`default_field`).

    Cut is ``nn.Hardtanh(-cutoff, cutoff)`` (MDP's ``CutoffNode``): every SFA output but
    the last is clipped to ``cutoff`` standard deviations (SFA outputs have unit
    variance). Without it the quadratic layers extrapolate: a rare event (the ball in a
    field it seldom visits) gives inputs far beyond a few std on new frames, the squares
    of which the training frames never bounded, and the top's outputs explode there
    (docs/results.md). None or inf: no Cut layers.

    Noise (``relative="feature"``): ``input_noise_std`` x the RMS pixel std on the frames,
    ``noise_std`` x the RMS std before every later switchboard and expansion; with a seed,
    the i-th Noise uses seed + i; ``top_noise_std`` (None: ``noise_std``) in the flat top.
    All default to 0 (the layers stay, as identities): the
    SFAs' rank rule already keeps the solves well posed, noise-free fields gave the best
    ball x at 50x50 of the settings tried (docs/results.md), and a streamed fit would draw
    the noise again on every pass. Every SFA keeps at most its count (``clip=True``).
    ``weights`` picks the field SFAs: ``"pooled"`` (the default) a plain `SFA`, one mean
    and covariance pooled over all positions, MDP's ``CloneLayer`` network; a few of its
    slowest outputs are position codes (constant in time, different between fields),
    harmless with these fields and the cut, and it followed ball x best at 100x100 and
    200x200 (docs/results.md); ``"field_means"`` `FieldSFA(shared=True)`, each field's own
    mean and one projection from the within-field statistics (no position codes);
    ``"separate"`` `FieldSFA` with separate weights per field (MDP's ``Layer``). ``matmul_dtype``
    is the dtype of the field SFAs' chunk products ("float32": about half the fit time);
    the top's SFAs use float64 (their inputs are small, and their rank decisions on
    560 quadratic terms need it).

    ``top_lags`` (with ``top_lag_outputs``) are the last SFA's ``lags`` (`SFA`): its
    ``top_lag_outputs`` slowest outputs rotated among themselves by their lagged
    covariances. Several of the network's slowest outputs are about equally slow, so SFA's
    basis among them is nearly arbitrary; within their span (and their total slowness) the
    lags choose outputs that change on different time scales: on Pong the ball's x and y
    and the paddle come out cleaner (docs/results.md, "Hierarchical SFA", session 23).
    Empty (the default): MDP's hinet network, level for level.

    Args:
        image_shape: ``(H, W)`` or ``(H, W, C)`` of the frames.
        seed: seed of the noise layers (the i-th uses seed + i).
        out_features: the features of the flat top, and of the output.
        field: level-1 field size in pixels; None: `default_field`.
        stride: level-1 stride; None: half the field.
        level_field: field size of the higher levels, in cells of the grid below.
        level_stride: stride of the higher levels.
        features: ``(reduce, out)`` per level: the first field SFA's and the second's
            output count (the last pair repeats for deeper levels).
        top_grid: levels are added until both sides of the grid are at most this.
        top_layers: SFA layers in the flat top (the first linear, the others quadratic).
        degree: the degree of every expansion.
        input_noise_std: noise on the frames (relative to the RMS pixel std).
        noise_std: noise before every later switchboard and expansion.
        top_noise_std: noise in the top; None: ``noise_std``.
        cutoff: the clip in standard deviations; None or inf: no clip.
        weights: ``"pooled"``, ``"field_means"`` or ``"separate"`` (above).
        channels_first: the frames are ``(C, H, W)`` flattened.
        matmul_dtype: ``"float32"`` or ``"float64"``, the field SFAs' chunk products.
        top_lags: the last SFA's tie-breaking lags (distinct ints >= 2); empty: none.
        top_lag_outputs: how many of its slowest outputs they rotate; None: all.

    Returns:
        An unfitted `HierarchicalSFA`, ``(..., T, H*W*C)`` -> ``(..., T, out_features)``.

    Raises:
        torch_sfa.errors.ArgumentError: a bad argument, with owner ``"hsfa_stack"``.

    Examples:
        ```python
        import torch
        import torch_sfa

        plan = torch_sfa.hsfa.hsfa_plan((100, 100))  # what hsfa_stack builds
        # three levels of fields: 100x100 pixels -> 19x19 -> 9x9 -> 4x4 grids
        assert [level.out_grid[:2] for level in plan] == [(19, 19), (9, 9), (4, 4)]
        hsfa = torch_sfa.hsfa_stack((100, 100), seed=0)
        ```
    """
    owner = "hsfa_stack"
    seed = check_seed(owner, "seed", seed)
    out_features = check_int(owner, "out_features", out_features)
    top_layers = check_int(owner, "top_layers", top_layers)
    degree = check_int(owner, "degree", degree)
    input_noise_std = check_nonnegative(owner, "input_noise_std", input_noise_std)
    noise_std = check_nonnegative(owner, "noise_std", noise_std)
    if cutoff is not None and not (isinstance(cutoff, float) and cutoff == math.inf):
        cutoff = check_positive(owner, "cutoff", cutoff)
    else:
        cutoff = None  # inf (a config's .inf) or None: no clipping
    top_noise_std = (
        noise_std
        if top_noise_std is None
        else check_nonnegative(owner, "top_noise_std", top_noise_std)
    )
    dtype = check_matmul_dtype(owner, "matmul_dtype", matmul_dtype)
    if weights not in FIELD_WEIGHTS:
        raise ArgumentError(owner, "weights", weights, f"must be one of {FIELD_WEIGHTS}")
    lags = check_lags(owner, top_lags, "top_lags")
    lag_outputs = check_lag_outputs(owner, top_lag_outputs, lags, "top_lag_outputs")
    shape = tuple(image_shape)
    if channels_first:
        if len(shape) != 3:
            raise ArgumentError(owner, "image_shape", image_shape, "must be (C, H, W) here")
        shape = (shape[1], shape[2], shape[0])
    plan = hsfa_plan(
        shape,
        field=field,
        stride=stride,
        level_field=level_field,
        level_stride=level_stride,
        features=features,
        top_grid=top_grid,
    )
    count = iter(range(1 << 30))

    def noise(std: float) -> Noise:
        i = next(count)
        return Noise(std, relative="feature", seed=None if seed is None else seed + i)

    def sfa(k: int, fields: bool = True, **top: object) -> nn.Module:
        if fields and weights == "pooled":  # one mean and covariance over all positions
            return SFA(k, clip=True, matmul_dtype=dtype)
        if fields:  # per-field means; one projection or one per field
            return FieldSFA(k, clip=True, matmul_dtype=dtype, shared=weights == "field_means")
        return SFA(k, clip=True, matmul_dtype=torch.float64, **top)  # the top: small, exact

    def cut() -> list[nn.Module]:
        return [] if cutoff is None else [nn.Hardtanh(-cutoff, cutoff)]

    mods: list[nn.Module] = []
    for i, level in enumerate(plan):
        mods += [
            noise(input_noise_std if i == 0 else noise_std),
            Switchboard(
                level.in_grid, level.field, level.stride, channels_first=channels_first and i == 0
            ),
            sfa(level.reduce),
            *cut(),
            noise(noise_std),
            PolynomialExpansion(degree),
            sfa(level.out),
            *cut(),
            JoinFields(),
        ]
    mods += [noise(top_noise_std), sfa(out_features, fields=False)]
    for _ in range(top_layers - 1):
        mods += [*cut(), noise(top_noise_std), PolynomialExpansion(degree)]
        mods += [sfa(out_features, fields=False)]
    if lags:
        mods[-1] = sfa(out_features, fields=False, lags=lags, lag_outputs=lag_outputs)
    return HierarchicalSFA(*mods)
