"""Whole receptive-field levels run in image layout: the fast forward of a fitted
hierarchical SFA network (`torch_sfa.hsfa_stack`), used by `torch_sfa.fitting.run_layers`.

A level is Switchboard -> SFA -> [Hardtanh] -> PolynomialExpansion -> SFA -> [Hardtanh]
-> JoinFields, each SFA weight-shared over the fields: a FieldSFA(shared) with per-field
means, or a plain pooled `SFA` with one mean for all fields (MDP's ``CloneLayer``;
``hsfa_stack``'s default). Identity Noise layers may sit before the expansion;
Hardtanh is a clip, MDP's CutoffNode. Layer by layer, its data changes
layout four times (fields into the leading dims, feature-major products, rows for the
GEMM, fields back into the features). Here a level's data stays an (N, K, rows, cols)
image batch, channels first, from the frames to the top, with one op per layer:

- Switchboard + SFA: the input minus the mean image (`centring`: the image whose
  fields are the per-field means, or as near as one image gets to a pooled mean, the rest
  a small per-field bias), then one strided convolution, the projections as filters;
- PolynomialExpansion: products of whole channel slabs (`monomials_along`, dim 0 of a
  block's channels-first monomials), in the expansion's order;
- FieldSFA after it: a 1x1 convolution (one GEMM per block of frames) and its per-field
  means (a bias, or subtracted first where the bias would lose precision);
- JoinFields + the next Switchboard: nothing; the image *is* the next level's grid (the
  grid ``(rows, cols, K)`` channels-last in the features is this image channels-first).

After the last level the image goes back to JoinFields' flat ``(..., T, rows*cols*K)``.
Same results as the layers one by one up to float rounding (tests/layers/
test_field_levels.py), several times faster (docs/results.md). Only
eval-ready levels qualify: fitted, weight-shared SFAs (the first's means within a
float32-safe bias of one image's fields), regular fields, and Noise that is the identity
(eval mode or std 0); anything else runs layer by layer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .expansion import PolynomialExpansion, monomials_along
from .field_sfa import FieldSFA
from .fields import JoinFields, Switchboard
from .linalg import fold_is_safe, folded_bias
from .noise import Noise
from .sfa import SFA

#: the expansion and the GEMM after it run in blocks of frames with this many bytes of
#: monomials (see `_level`)
_BLOCK_BYTES = 1 << 22


@dataclass(frozen=True)
class FieldLevel:
    """One matched level and ``end``, the index of the layer after its JoinFields."""

    switchboard: Switchboard
    reduce: SFA  # a FieldSFA(shared) or a plain pooled SFA, as ``out``
    expansion: PolynomialExpansion
    out: SFA
    end: int
    mean_image: Tensor  # (C, H, W) float64: the image whose fields centre reduce's input
    cut_reduce: tuple[float, float] | None = None  # nn.Hardtanh bounds after reduce
    cut_out: tuple[float, float] | None = None  # ... after out
    # (K, rows, cols) float64: reduce's output for the fields of mean_image minus its
    # means (None where they are that image's fields, as a fitted FieldSFA's are)
    reduce_bias: Tensor | None = None


def _is_identity(m: nn.Module) -> bool:
    return isinstance(m, Noise) and (not m.training or m.std == 0)


def _cut_at(layers: Sequence[nn.Module], i: int) -> tuple[tuple[float, float] | None, int]:
    """The bounds of an ``nn.Hardtanh`` at ``layers[i]`` (a clip, MDP's CutoffNode) and
    the index after it; (None, i) if there is none."""
    m = layers[i] if i < len(layers) else None
    if isinstance(m, nn.Hardtanh):
        return (float(m.min_val), float(m.max_val)), i + 1
    return None, i


def _skip_identities(layers: Sequence[nn.Module], i: int) -> int:
    while i < len(layers) and _is_identity(layers[i]):
        i += 1
    return i


def _shared_fit(m: nn.Module, in_features: int, fields: int) -> bool:
    """A fitted SFA with one projection for all ``fields``: FieldSFA(shared), or a plain
    `SFA` (pooled; not a subclass, whose forward may differ)."""
    if isinstance(m, FieldSFA):
        return m.shared and m.is_fitted and m.in_features == in_features and m.fields == fields
    return type(m) is SFA and m.is_fitted and m.in_features == in_features


def field_means(layer: SFA, fields: int) -> Tensor:
    """The (P, D) means a weight-shared SFA subtracts from each field: a FieldSFA's own,
    or a pooled SFA's one mean for every field."""
    return layer.mean if layer.mean.ndim == 2 else layer.mean.expand(fields, -1)


#: `centring` takes per-field means whose largest deviation from one image's moves an
#: output by at most this as that image's (the outputs of an SFA have unit variance):
#: float32 rounding
MEAN_IMAGE_TOL = 1e-5


def centring(sb: Switchboard, layer: SFA) -> tuple[Tensor, Tensor | None] | None:
    """How a level centres ``layer``'s fields (cut by ``sb``) in image layout: the (C, H, W)
    image whose fields are nearest the layer's per-field means (`field_means`; each pixel
    the average of the means that cover it), and the (K, rows, cols) bias the rest needs
    after the convolution, ``(fields of the image - means) @ projection``, or None where
    the image's fields are the means (`MEAN_IMAGE_TOL`). A FieldSFA fitted on a
    Switchboard's fields has such means (each field's mean is the mean of its cells, up to
    the rounding of its sums); a pooled SFA's one mean generally is not one image's fields,
    so it takes the bias. Subtracting the image keeps float32 precise whatever the means'
    size, unlike folding them whole into a bias; None if the rest is too large to fold
    (`fold_is_safe`), and the layers run one by one."""
    h, w, c = sb.in_grid
    (fh, fw), steps = sb.field, sb.steps
    means = field_means(layer, sb.fields).to(torch.float64)
    p = means.shape[0]
    cols = means.reshape(p, fh, fw, c).permute(0, 3, 1, 2)
    cols = cols.reshape(p, -1).T[None]  # (1, C*fh*fw, P), unfold's layout
    total = F.fold(cols, (h, w), sb.field, stride=steps)
    count = F.fold(torch.ones_like(cols), (h, w), sb.field, stride=steps)
    image = total / count.clamp_min(1.0)
    gap = (F.unfold(image, sb.field, stride=steps) - cols)[0].T  # (P, C*fh*fw)
    gap = gap.reshape(p, c, fh, fw).permute(0, 2, 3, 1).reshape(p, -1)  # the fields' order
    proj = layer.projection.to(torch.float64)
    if float((gap.abs() @ proj.abs()).max()) <= MEAN_IMAGE_TOL:
        return image[0], None
    if not fold_is_safe(gap, proj):
        return None
    rows, cols_ = sb.out_grid
    return image[0], (gap @ proj).T.reshape(-1, rows, cols_)


def _cached_centring(sb: Switchboard, layer: SFA) -> tuple[Tensor, Tensor | None] | None:
    """`centring`, kept on the layer until its buffers change (a rollout runs the network
    thousands of times; the fold and its check cost about 1 ms)."""
    mean, proj = layer.mean, layer.projection
    try:
        key = (id(sb), sb.in_grid, sb.field, mean._version, proj._version)
    except RuntimeError:  # inference tensors (assigned by hand) have no version counter
        return centring(sb, layer)
    cached = layer.__dict__.get("_centring_cache")
    if cached is None or cached[0] != key or cached[1] is not mean or cached[2] is not proj:
        cached = (key, mean, proj, centring(sb, layer))
        layer.__dict__["_centring_cache"] = cached
    return cached[3]


def match_level(layers: Sequence[nn.Module], i: int, dtype: torch.dtype) -> FieldLevel | None:
    """The level that starts with the Switchboard ``layers[i]``, or None if the layers
    from i are not an eval-ready level (see the module docstring)."""
    if i >= len(layers):
        return None
    sb = layers[i]
    if not (isinstance(sb, Switchboard) and sb.regular):
        return None
    reduce = layers[i + 1] if i + 1 < len(layers) else None
    if not _shared_fit(reduce, sb.field_features, sb.fields):
        return None
    cut_reduce, j = _cut_at(layers, i + 2)
    j = _skip_identities(layers, j)
    expansion = layers[j] if j < len(layers) else None
    if not isinstance(expansion, PolynomialExpansion):
        return None
    out = layers[j + 1] if j + 1 < len(layers) else None
    k = reduce.projection.shape[-1]
    if not _shared_fit(out, expansion.output_size(k), sb.fields):
        return None
    cut_out, j = _cut_at(layers, j + 2)
    join = layers[j] if j < len(layers) else None
    if not isinstance(join, JoinFields):
        return None
    centred = _cached_centring(sb, reduce)
    if centred is None:
        return None
    image, bias = centred
    return FieldLevel(sb, reduce, expansion, out, j + 1, image, cut_reduce, cut_out, bias)


def match_levels(layers: Sequence[nn.Module], i: int, dtype: torch.dtype) -> list[FieldLevel]:
    """The chain of eval-ready levels from ``layers[i]``, each reading the grid the one
    before it gives (identity Noise between them is skipped); empty if none starts at i."""
    levels: list[FieldLevel] = []
    level = match_level(layers, i, dtype)
    while level is not None:
        levels.append(level)
        nxt = match_level(layers, _skip_identities(layers, level.end), dtype)
        if nxt is None or nxt.switchboard.channels_first:
            break
        rows, cols = level.switchboard.out_grid
        if nxt.switchboard.in_grid != (rows, cols, level.out.projection.shape[-1]):
            break  # inconsistent: the layers one by one raise the error
        level = nxt
    return levels


def _centred_convolution(img: Tensor, level: FieldLevel, weight: Tensor) -> Tensor:
    """The level's convolution of ``img`` minus its mean image, centred in blocks of
    frames of `_BLOCK_BYTES` into one reused buffer: a whole-batch ``img - mean`` is a
    fresh tensor as large as the input, which the allocator maps anew on every call, and
    its page faults cost more than the subtraction (docs/results.md)."""
    mean = level.mean_image.to(img.dtype)
    if img.requires_grad:
        return level.switchboard.convolve(img - mean, weight)
    per = max(1, _BLOCK_BYTES // (img[0].numel() * img.element_size()))
    buf = torch.empty_like(img[:per])
    parts = []
    for a in range(0, img.shape[0], per):
        block = buf[: min(per, img.shape[0] - a)]
        torch.sub(img[a : a + per], mean, out=block)
        parts.append(level.switchboard.convolve(block, weight))
    return parts[0] if len(parts) == 1 else torch.cat(parts)


def _level(img: Tensor, level: FieldLevel, next_mean: Tensor | None, centre: bool) -> Tensor:
    """(N, C, H, W) -> (N, K, rows, cols), channels-last in memory: one level, its output
    centred by ``next_mean`` (the next level's mean image) if given.

    The input is centred here (``centre``: the frames) or has the mean image subtracted
    already (by the level below). The expansion and the 1x1 GEMM go in blocks of frames
    whose monomials fit ``_BLOCK_BYTES`` (the level's widest data, kept in the CPU
    caches): per block, the convolution's output is copied (and clipped, with a cut)
    straight into one reused buffer of the block's monomials, feature-major (M, frames *
    P), so the expansion multiplies whole channel slabs of the block and the GEMM is one
    mm whose output is (frames, P, K), the channels-last memory the next strided
    convolution is fastest on; the bias, cut and shift follow on the block.
    The second SFA's per-field means are folded into a bias where that is safe in the
    input's dtype (`fold_is_safe`), else subtracted from the monomials; without a cut
    after it, the bias also takes the next level's centring."""
    sb, dtype = level.switchboard, img.dtype
    weight = level.reduce.projection.to(dtype)
    y = _centred_convolution(img, level, weight) if centre else sb.convolve(img, weight)
    if level.reduce_bias is not None:  # the rest of the means (a pooled SFA's)
        rest = level.reduce_bias.to(dtype)
        y = y + rest if y.requires_grad else y.add_(rest)
    n, k, rows, cols = y.shape
    out = level.out
    w = out.projection.to(dtype)  # (M, K)
    m, p = w.shape[0], rows * cols
    degree = level.expansion.degree
    fold = dtype == torch.float64 or fold_is_safe(out.mean, out.projection)
    # the per-field means as a bias (P, K), or as an image to subtract from the monomials
    bias = folded_bias(out.mean, out.projection, dtype) if fold else None
    means = None if fold else field_means(out, p).to(dtype).T.reshape(m, rows, cols)
    shift = None if next_mean is None else next_mean.to(dtype).permute(1, 2, 0).reshape(p, -1)
    if level.cut_out is None and shift is not None:  # one add for both
        bias, shift = (-shift if bias is None else bias - shift), None
    cut1, cut2 = level.cut_reduce, level.cut_out
    if y.requires_grad:  # autograd: no buffers written in place
        y = y if cut1 is None else y.clamp(*cut1)
        e = monomials_along(y, degree, 1)
        e = e if fold else e - means
        z = torch.matmul(e.view(n, m, p).transpose(1, 2), w)
        z = z if bias is None else z + bias
        z = z if cut2 is None else z.clamp(*cut2)
        z = z if shift is None else z - shift
        return z.view(n, rows, cols, -1).permute(0, 3, 1, 2)
    per = max(1, _BLOCK_BYTES // (m * p * y.element_size()))
    z = y.new_empty(n, p, w.shape[1])
    # one buffer for every block (a fresh one would fault its pages in each time), the
    # monomials feature-major, (m, frames * p): the products are long slabs, and the GEMM
    # is one mm whose output is already (frames, p, K)
    buf = y.new_empty(m * min(per, n) * p)
    for a in range(0, n, per):
        b = min(per, n - a)
        e = buf[: m * b * p].view(m, b * p)
        head = e[:k].view(k, b, rows, cols)
        src = y[a : a + b].transpose(0, 1)
        if cut1 is None:
            head.copy_(src)
        else:
            torch.clamp(src, *cut1, out=head)
        monomials_along(e[:k], degree, 0, out=e)
        if not fold:
            e.view(m, b, p).sub_(means.view(m, 1, p))
        # the block's outputs are still in the caches for the bias, the cut and the shift
        zb = z[a : a + b]
        torch.mm(e.T, w, out=zb.view(b * p, -1))
        if bias is not None:
            zb.add_(bias)
        if cut2 is not None:
            zb.clamp_(*cut2)
        if shift is not None:
            zb.sub_(shift)
    return z.view(n, rows, cols, -1).permute(0, 3, 1, 2)


def run_levels(levels: Sequence[FieldLevel], x: Tensor) -> Tensor:
    """Flat frames ``(..., T, D)`` through the chained ``levels``: ``(..., T, P*K)`` in
    JoinFields' layout, as the layers one by one give it up to float rounding."""
    first = levels[0].switchboard
    x = first.check_input(x)
    img = first.image(x.reshape(-1, x.shape[-1]))
    for i, level in enumerate(levels):
        nxt = levels[i + 1].mean_image if i + 1 < len(levels) else None
        img = _level(img, level, nxt, centre=i == 0)
    return img.permute(0, 2, 3, 1).reshape(*x.shape[:-1], -1)  # fields-major, K last
