"""Batched anti-aliased raster primitives.

All coordinates are in pixels: pixel ``(i, j)`` covers ``[j, j + 1] x [i, i + 1]``
(x to the right, y down, row ``i``, column ``j``). A pixel's value is the fraction
of its area the shape covers, so sub-pixel motion changes pixel values smoothly.

- Axis-aligned rectangles are separable and exact: the coverage is the outer
  product of two 1-D interval coverages (``interval_coverage``).
- Discs and rotated rectangles are cut into a few horizontal strips per pixel row;
  in each strip the shape is replaced by an x-interval that is exact in x. For the
  disc the interval has the strip's exact area (``disc_patch``), so the total
  intensity is exact; for rotated rectangles it is the midpoint chord
  (``strip_coverage``). This is supersampling in y only, exact in x.

No function loops over environments or pixels; everything broadcasts over the
leading batch dimension.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def interval_coverage(lo: Tensor, hi: Tensor, n: int) -> Tensor:
    """Length of ``[lo, hi]`` inside each pixel ``[i, i + 1]``, ``i = 0..n-1``.

    ``lo`` and ``hi`` broadcast together to ``(...)``; the result is ``(..., n)``.
    Exact; an empty interval (``hi <= lo``) gives zeros.
    """
    lo, hi = torch.broadcast_tensors(torch.as_tensor(lo), torch.as_tensor(hi))
    edges = torch.arange(n, device=lo.device, dtype=lo.dtype)
    hi = torch.maximum(hi, lo)
    return (hi[..., None] - edges).clamp_(0.0, 1.0) - (lo[..., None] - edges).clamp_(0.0, 1.0)


def rect_coverage(
    x0: Tensor, x1: Tensor, y0: Tensor, y1: Tensor, height: int, width: int
) -> Tensor:
    """Exact area coverage ``(..., height, width)`` of the rectangles ``[x0, x1] x [y0, y1]``."""
    cov_y = interval_coverage(y0, y1, height)
    cov_x = interval_coverage(x0, x1, width)
    return cov_y[..., :, None] * cov_x[..., None, :]


def strip_coverage(lo: Tensor, hi: Tensor, width: int, sub_rows: int) -> Tensor:
    """Average strip intervals into pixel rows, exact in x.

    ``lo``/``hi``: ``(B, H * sub_rows)`` x-intervals of each horizontal strip, strips
    ordered top to bottom, ``sub_rows`` per pixel row; ``hi < lo`` means empty.
    Returns ``(B, H, width)``.

    Instead of evaluating every interval against every column, each interval end
    scatters its two fractional weights into a per-row difference buffer and one
    ``cumsum`` along x turns the buffer into coverage: cost ``O(B H (k + W))``
    instead of ``O(B H k W)``.
    """
    b, hk = lo.shape
    h = hk // sub_rows
    lo = lo.clamp(0.0, float(width))
    hi = torch.maximum(hi.clamp(0.0, float(width)), lo)
    i_lo, i_hi = lo.floor(), hi.floor()
    f_lo, f_hi = lo - i_lo, hi - i_hi
    w = 1.0 / sub_rows
    stride = width + 2
    offset = (torch.arange(hk, device=lo.device) // sub_rows) * stride  # (H*k,)
    i_lo = i_lo.long() + offset
    i_hi = i_hi.long() + offset
    index = torch.cat((i_lo, i_lo + 1, i_hi, i_hi + 1), dim=1)
    values = torch.cat(((1.0 - f_lo) * w, f_lo * w, (f_hi - 1.0) * w, f_hi * -w), dim=1)
    buf = torch.zeros(b, h * stride, device=lo.device, dtype=lo.dtype)
    buf.scatter_add_(1, index, values)
    return buf.view(b, h, stride).cumsum(-1)[..., :width].clamp(0.0, 1.0)


def _chord_integral(t: Tensor, radius: float) -> Tensor:
    """Integral of the chord length ``2 sqrt(r^2 - s^2)`` from ``s = 0`` to ``t`` (|t| <= r)."""
    r2 = radius * radius
    root = (r2 - t * t).clamp_(min=0.0).sqrt_()
    return t * root + r2 * torch.asin((t / radius).clamp_(-1.0, 1.0))


def disc_patch(
    cx: Tensor, cy: Tensor, radius: float, height: int, width: int, strips: int = 4
) -> tuple[Tensor, Tensor]:
    """Coverage of discs on a small patch around each centre.

    ``cx, cy``: ``(B,)`` centres in pixels; ``radius`` in pixels. Returns
    ``(values, index)``, both ``(B, P * P)`` with ``P = ceil(2 r) + 1``: the coverage
    and the flat pixel index ``row * width + col`` into a ``(height, width)`` frame.
    Entries outside the frame have value 0 and a clamped (valid) index, so they can
    be added with ``scatter_add_`` safely.

    The part of the disc inside each pixel row is cut into ``strips`` horizontal
    strips of equal height; each strip is drawn as an x-interval centred on ``cx``
    (exact coverage in x) whose length is the disc's exact mean chord over the strip.
    So the summed coverage equals the disc area to float precision, every pixel
    varies continuously with the centre, and the shape error shrinks with ``strips``
    whatever the disc's size in pixels.
    """
    b = cx.shape[0]
    p = math.ceil(2.0 * radius) + 1
    opts = {"device": cx.device, "dtype": cx.dtype}
    offs = torch.arange(p, **opts)
    rows = torch.floor(cy - radius)[:, None] + offs  # (B, P)
    cols = torch.floor(cx - radius)[:, None] + offs  # (B, P)
    top = (rows - cy[:, None]).clamp_(-radius, radius)  # row extent relative to the centre
    bot = (rows + (1.0 - cy[:, None])).clamp_(-radius, radius)
    dh = (bot - top).mul_(1.0 / strips)  # (B, P) strip height in this row
    edges = top[:, :, None] + dh[:, :, None] * torch.arange(strips + 1, **opts)  # (B,P,S+1)
    area = _chord_integral(edges, radius).diff(dim=-1)  # (B, P, S)
    half = area.mul_(0.5).div_(dh.clamp(min=1e-12)[:, :, None])  # half of the mean chord
    rel = (cols - cx[:, None])[:, None, :, None]  # (B, 1, P, 1) column left edges
    cov = (half[:, :, None, :] - rel).clamp_(0.0, 1.0)
    cov -= (rel.neg() - half[:, :, None, :]).clamp_(0.0, 1.0)
    values = cov.sum(-1).mul_(dh[:, :, None])  # (B, P, P)
    ok = ((rows >= 0) & (rows < height))[:, :, None] & ((cols >= 0) & (cols < width))[:, None, :]
    values = values.masked_fill_(~ok, 0.0)
    ri = rows.clamp(0, height - 1).long()
    ci = cols.clamp(0, width - 1).long()
    index = ri[:, :, None] * width + ci[:, None, :]
    return values.reshape(b, p * p), index.reshape(b, p * p)


def paste_add(frames: Tensor, values: Tensor, index: Tensor) -> Tensor:
    """Add patch ``values`` at flat ``index`` into ``frames`` ``(B, H, W)`` in place, capped at 1.

    Shapes drawn into one frame are disjoint, so the sum is the union's coverage;
    the cap only removes float rounding above 1.
    """
    flat = frames.view(frames.shape[0], -1)
    current = flat.gather(1, index)
    flat.scatter_add_(1, index, torch.minimum(values, 1.0 - current))
    return frames


def linear_interval(
    a: Tensor, c: Tensor, lo: float, hi: float, big: float
) -> tuple[Tensor, Tensor]:
    """The x-interval where ``lo <= a * x + c <= hi``, as ``(x_lo, x_hi)``.

    ``a == 0`` gives ``(-big, big)`` when ``c`` is inside, an empty interval otherwise.
    """
    flat = a.abs() < 1e-12
    safe = torch.where(flat, torch.ones_like(a), a)
    t0 = (lo - c) / safe
    t1 = (hi - c) / safe
    x_lo = torch.minimum(t0, t1)
    x_hi = torch.maximum(t0, t1)
    inside = (c >= lo) & (c <= hi)
    x_lo = torch.where(flat, torch.where(inside, -big, big), x_lo)
    x_hi = torch.where(flat, torch.where(inside, big, -big), x_hi)
    return x_lo, x_hi


def rotated_rect_strips(
    bx: Tensor,
    by: Tensor,
    dx: Tensor,
    dy: Tensor,
    length: float,
    half_width: float,
    strip_y: Tensor,
) -> tuple[Tensor, Tensor]:
    """X-intervals of rotated rectangles on horizontal lines.

    The rectangle starts at ``(bx, by)`` (``(B,)``), runs ``length`` along the unit
    vector ``(dx, dy)`` and is ``2 * half_width`` wide. ``strip_y`` ``(S,)`` are the
    line heights. Returns ``(lo, hi)`` of shape ``(B, S)``; ``hi < lo`` means empty.
    """
    rel = strip_y[None, :] - by[:, None]  # (B, S)
    # along = dx * (x - bx) + dy * rel in [0, length]
    a_u = dx[:, None].expand_as(rel)
    c_u = dy[:, None] * rel - dx[:, None] * bx[:, None]
    # across = -dy * (x - bx) + dx * rel in [-hw, hw]
    a_v = -dy[:, None].expand_as(rel)
    c_v = dx[:, None] * rel + dy[:, None] * bx[:, None]
    big = 1e6
    lo_u, hi_u = linear_interval(a_u, c_u, 0.0, length, big)
    lo_v, hi_v = linear_interval(a_v, c_v, -half_width, half_width, big)
    return torch.maximum(lo_u, lo_v), torch.minimum(hi_u, hi_v)
