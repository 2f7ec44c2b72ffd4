"""Receptive fields for hierarchical SFA: `Switchboard` cuts a grid into overlapping
fields, `JoinFields` puts the fields' outputs back into one feature vector.

Conventions, stated once:

- A grid of ``(height, width, channels)`` cells travels flattened in the feature dim,
  row-major with the channels last (cell (i, j) channel c at ``(i * width + j) * channels
  + c``): a flattened frame of ``collect`` is the grid ``(H, W, 1)``.
- `Switchboard` moves the fields into the leading dims: ``(..., T, H*W*C)`` becomes
  ``(..., P, T, fh*fw*C)`` with P = rows x cols fields (row-major), each field's cells in
  the same grid order. Time stays at dim -2 and features at dim -1, so every layer of
  this library applies to all fields at once with one set of weights, its statistics
  pooled over the positions (MDP's ``CloneLayer``): a field is one more independent
  sequence. `torch_sfa.FieldSFA` keeps separate weights per field (MDP's ``Layer``).
- `JoinFields` turns ``(..., P, T, K)`` back into ``(..., T, P*K)``: the grid
  ``(rows, cols, K)`` of the next level.

Field positions: along each axis, ``ceil((n - f) / s) + 1`` fields of size f start at
``round(linspace(0, n - f, count))``. With ``(n - f) % s == 0`` these are the multiples
of s (MDP's ``Rectangular2dSwitchboard``); otherwise the spacing is slightly below s and
the last field is flush with the border, so every cell is covered for any grid size
(MDP refuses such sizes).
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor, nn

from ..errors import ArgumentError
from .base import ProjectionLayer
from .data import check_float
from .linalg import fold_is_safe, folded_bias


def _pair(owner: str, name: str, value: int | tuple[int, int]) -> tuple[int, int]:
    pair = (value, value) if isinstance(value, int) else tuple(value)
    if len(pair) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in pair):
        raise ArgumentError(owner, name, value, "must be an int or a pair of ints")
    if min(pair) < 1:
        raise ArgumentError(owner, name, value, "must be >= 1")
    return pair  # type: ignore[return-value]


def _step(offsets: list[int]) -> int:
    """The common spacing of evenly spaced offsets (1 for a single one), else 0."""
    if len(offsets) == 1:
        return 1
    step = offsets[1] - offsets[0]
    return step if all(b - a == step for a, b in itertools.pairwise(offsets)) else 0


def field_offsets(n: int, field: int, stride: int) -> list[int]:
    """Start offsets of the fields along an axis of n cells (see the module docstring)."""
    count = math.ceil((n - field) / stride) + 1
    if count == 1:
        return [0]
    return [round(i * (n - field) / (count - 1)) for i in range(count)]


class Switchboard(nn.Module):
    """Cut the grid ``in_grid = (height, width, channels)`` (flattened in the feature dim)
    into overlapping ``field`` x ``field`` receptive fields spaced at most ``stride``
    apart: ``(..., T, H*W*C)`` -> ``(..., P, T, fh*fw*C)``. ``channels_first=True`` reads
    the input as ``(C, H, W)`` flattened (e.g. the two frames of a time frame); the fields
    are channels-last either way.

    Stateless and differentiable (strided views and one copy). ``out_grid`` is the (rows,
    cols) grid of fields, ``field_features`` the width of one field. Episode starts
    ``(..., T)`` become ``(..., P, T)`` (`transform_starts`, used by `torch_sfa.fit`).

    Args:
        in_grid: ``(H, W)`` or ``(H, W, C)`` of the flattened input.
        field: the field size, an int or ``(fh, fw)``; at most the grid.
        stride: the largest spacing between fields, an int or a pair; None: ``field``
            (no overlap). Where the fields do not tile the grid at exactly this stride they
            are spread evenly, so that every cell is covered (`field_offsets`).
        channels_first: read the input as ``(C, H, W)`` flattened.

    Raises:
        torch_sfa.errors.ArgumentError: a bad grid, field or stride (a field larger than
            the grid, ...).

    Examples:
        ```python
        import torch
        import torch_sfa

        sb = torch_sfa.Switchboard((10, 10), field=4, stride=2)
        x = torch.rand(3, 50, 100)  # 3 sequences of 50 frames of 10x10
        assert sb(x).shape == (3, 16, 50, 16)  # 4 x 4 fields of 4x4 pixels
        ```
    """

    def __init__(
        self,
        in_grid: tuple[int, int] | tuple[int, int, int],
        field: int | tuple[int, int],
        stride: int | tuple[int, int] | None = None,
        *,
        channels_first: bool = False,
    ) -> None:
        super().__init__()
        self.channels_first = bool(channels_first)
        name = type(self).__name__
        grid = tuple(in_grid)
        if len(grid) == 2:
            grid = (*grid, 1)
        if len(grid) != 3 or not all(isinstance(v, int) and v >= 1 for v in grid):
            raise ArgumentError(
                name, "in_grid", in_grid, "must be (height, width) or (height, width, channels)"
            )
        self.in_grid: tuple[int, int, int] = grid  # type: ignore[assignment]
        self.field = _pair(name, "field", field)
        self.stride = _pair(name, "stride", self.field if stride is None else stride)
        h, w, c = self.in_grid
        if self.field[0] > h or self.field[1] > w:
            raise ArgumentError(name, "field", field, f"is larger than the grid {h}x{w} it cuts")
        rows = field_offsets(h, self.field[0], self.stride[0])
        cols = field_offsets(w, self.field[1], self.stride[1])
        self.out_grid = (len(rows), len(cols))
        self._offsets = (rows, cols)

    @property
    def in_features(self) -> int:
        return math.prod(self.in_grid)

    @property
    def fields(self) -> int:
        return self.out_grid[0] * self.out_grid[1]

    @property
    def field_features(self) -> int:
        return self.field[0] * self.field[1] * self.in_grid[2]

    def check_input(self, x: Tensor) -> Tensor:
        """Refuse anything but a float (..., T, H*W*C) tensor, naming the Switchboard."""
        name = type(self).__name__
        check_float(name, x)
        if x.ndim < 2 or x.shape[-1] != self.in_features:
            raise ValueError(
                f"{name}: expected (..., T, {self.in_features}) input (the grid "
                f"{self.in_grid} flattened), got shape {tuple(x.shape)}"
            )
        return x

    def forward(self, x: Tensor) -> Tensor:
        self.check_input(x)
        h, w, c = self.in_grid
        (fh, fw), (rows, cols) = self.field, self._offsets
        t = x.shape[-2]
        # windows at every offset are a view (unfold); a regular grid of fields is a
        # strided view of it, an irregular one one gather; then one copy into
        # (L, rows, cols, T, fh, fw, C)
        if self.channels_first:
            v = x.reshape(-1, t, c, h, w).permute(0, 1, 3, 4, 2)
        else:
            v = x.reshape(-1, t, h, w, c)
        step_r, step_c = _step(rows), _step(cols)
        if step_r and step_c:
            v = v.unfold(2, fh, step_r).unfold(3, fw, step_c)
        else:
            v = v.unfold(2, fh, 1).unfold(3, fw, 1)
            r = torch.tensor(rows, device=x.device)
            q = torch.tensor(cols, device=x.device)
            v = v[:, :, r[:, None], q[None, :]]
        v = v.permute(0, 2, 3, 1, 5, 6, 4)  # (L, rows, cols, T, fh, fw, C)
        return v.reshape(*x.shape[:-2], self.fields, t, self.field_features)

    @property
    def steps(self) -> tuple[int, int]:
        """The spacing of the fields along rows and columns (0 where it is uneven)."""
        return (_step(self._offsets[0]), _step(self._offsets[1]))

    @property
    def regular(self) -> bool:
        """Whether the fields are evenly spaced on both axes (a strided convolution)."""
        return bool(_step(self._offsets[0]) and _step(self._offsets[1]))

    def project(self, x: Tensor, layer: ProjectionLayer) -> Tensor:
        """``layer(self(x))`` for a fitted shared ``(x - mean) @ projection`` layer (SFA,
        PCA, ...) without materializing the fields: one strided convolution of the frames
        with the K projections as filters, bias ``-mean @ projection``. Needs `regular`
        fields; the result equals the two-step one up to float rounding (the fold of the
        mean is exact in real arithmetic; `HierarchicalSFA` checks it is safe in float32)."""
        t = x.shape[-2]
        proj = layer.projection.to(x.dtype)  # (fh*fw*c, K), features in (fh, fw, c) order
        k = proj.shape[1]
        bias = folded_bias(layer.mean, layer.projection, x.dtype)  # (K,), or (P, K)
        shared_bias = bias if bias.ndim == 1 else None
        y = self.convolve(self.image(x), proj, shared_bias)  # (L*T, K, r, c)
        y = y.reshape(-1, t, k, self.fields).permute(0, 3, 1, 2)  # (L, P, T, K)
        if shared_bias is None:
            y = y + bias[:, None, :]
        return y.reshape(*x.shape[:-2], self.fields, t, k)

    def image(self, x: Tensor) -> Tensor:
        """Flat frames (..., H*W*C) as an (N, C, H, W) image batch (a view)."""
        h, w, c = self.in_grid
        if self.channels_first:
            return x.reshape(-1, c, h, w)
        return x.reshape(-1, h, w, c).permute(0, 3, 1, 2)

    def convolve(self, img: Tensor, projection: Tensor, bias: Tensor | None = None) -> Tensor:
        """The (N, C, H, W) image's fields times ``projection`` (fh*fw*C, K) (features in
        the fields' (fh, fw, C) order) as one strided convolution: (N, K, rows, cols).
        Needs `regular` fields."""
        (fh, fw), c = self.field, self.in_grid[2]
        k = projection.shape[1]
        weight = projection.T.reshape(k, fh, fw, c).permute(0, 3, 1, 2)
        return torch.nn.functional.conv2d(img, weight, bias, stride=self.steps)

    def transform_starts(self, starts: Tensor) -> Tensor:
        """Episode starts (..., T) of the input -> (..., P, T) of the fields."""
        return starts.unsqueeze(-2).expand(*starts.shape[:-1], self.fields, starts.shape[-1])

    def extra_repr(self) -> str:
        return (
            f"in_grid={self.in_grid}, field={self.field}, stride={self.stride}, "
            f"out_grid={self.out_grid}" + (", channels_first=True" if self.channels_first else "")
        )


class JoinFields(nn.Module):
    """``(..., P, T, K)`` -> ``(..., T, P*K)``: the fields' outputs as one feature vector,
    field-major (the grid (rows, cols, K) of the next `Switchboard`). Stateless.

    Raises:
        ValueError: input with fewer than 3 dims.
    """

    def forward(self, x: Tensor) -> Tensor:
        name = type(self).__name__
        check_float(name, x)
        if x.ndim < 3:
            raise ValueError(
                f"{name}: expected (..., P, T, K) input (fields, time, features), "
                f"got shape {tuple(x.shape)}"
            )
        return x.movedim(-3, -2).flatten(-2)

    def transform_starts(self, starts: Tensor) -> Tensor:
        """Episode starts (..., P, T) of the fields -> (..., T) (the same for every field)."""
        return starts[..., 0, :]


def can_project(layer: nn.Module, after: nn.Module | None, x: Tensor) -> bool:
    """Whether ``after(layer(x))`` may run as ``layer.project(x, after)``: a regular
    Switchboard, then a fitted shared projection (SFA, or FieldSFA(shared=True) with its
    per-field means; not separate weights) of its fields' width
    whose mean folds into a bias without losing precision in x's dtype."""
    from .field_sfa import FieldSFA

    if not (isinstance(layer, Switchboard) and layer.regular):
        return False
    if isinstance(after, FieldSFA) and not (after.shared and after.is_fitted):
        return False
    if not (isinstance(after, ProjectionLayer) and after.is_fitted):
        return False
    if after.in_features != layer.field_features or not isinstance(x, Tensor):
        return False
    return x.dtype == torch.float64 or fold_is_safe(after.mean, after.projection)


def rows_before_join(layer: nn.Module, after: nn.Module | None) -> bool:
    """Whether ``layer`` is a shared projection whose result JoinFields regroups next: it
    should then give rows (`ProjectionLayer.forward_rows`), not a feature-major view."""
    from .field_sfa import FieldSFA

    return (
        isinstance(after, JoinFields)
        and isinstance(layer, ProjectionLayer)
        and not isinstance(layer, FieldSFA)
        and type(layer).forward is ProjectionLayer.forward
    )
