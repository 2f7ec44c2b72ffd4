"""Receptive fields: Switchboard and JoinFields against explicit slicing, shared weights
against SFA on the stacked fields, FieldSFA against one SFA fit per field (float64)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

import torch_sfa as ts
from torch_sfa.errors import ArgumentError
from torch_sfa.layers.fields import field_offsets


def slow_signals(b: int, t: int, d: int, seed: int = 0) -> torch.Tensor:
    """(b, t, d) float64 mixtures of slow and fast sources: a well-posed SFA problem."""
    g = torch.Generator().manual_seed(seed)
    time = torch.linspace(0, 1, t, dtype=torch.float64)
    freqs = torch.rand(d, generator=g, dtype=torch.float64) * 20 + 1
    phase = torch.rand(b, 1, d, generator=g, dtype=torch.float64) * 6.3
    src = torch.sin(freqs * 6.3 * time[:, None] + phase)
    mix = torch.randn(d, d, generator=g, dtype=torch.float64)
    return src @ mix + 0.1 * torch.randn(b, t, d, generator=g, dtype=torch.float64)


def reference_fields(x: torch.Tensor, sb: ts.Switchboard, channels_first: bool = False):
    """The fields by explicit slicing of the image, one field at a time."""
    h, w, c = sb.in_grid
    fh, fw = sb.field
    lead = x.shape[:-1]
    img = x.reshape(*lead, c, h, w).movedim(-3, -1) if channels_first else x.reshape(*lead, h, w, c)
    rows = field_offsets(h, fh, sb.stride[0])
    cols = field_offsets(w, fw, sb.stride[1])
    fields = [
        img[..., r : r + fh, q : q + fw, :].reshape(*lead, fh * fw * c) for r in rows for q in cols
    ]
    return torch.stack(fields, -3)


@pytest.mark.parametrize(
    ("grid", "field", "stride"),
    [
        ((12, 10, 1), 4, 3),  # irregular spacing on both axes
        ((9, 9, 16), 4, 2),  # channels, irregular
        ((19, 19, 3), 5, 2),  # regular: (19 - 5) % 2 == 0
        ((7, 5, 2), (3, 2), (2, 1)),  # rectangular fields
        ((5, 5, 1), 5, 5),  # one field
    ],
)
def test_switchboard_equals_slicing(grid, field, stride):
    sb = ts.Switchboard(grid, field, stride)
    x = torch.randn(2, 3, grid[0] * grid[1] * grid[2])
    assert torch.equal(sb(x), reference_fields(x, sb))
    assert sb(x).shape == (2, sb.fields, 3, sb.field_features)
    assert torch.equal(sb(x[0]), reference_fields(x[0], sb))  # (T, D): no leading dims


def test_switchboard_channels_first():
    sb = ts.Switchboard((6, 8, 2), 4, 2, channels_first=True)
    x = torch.randn(4, 5, 96)
    assert torch.equal(sb(x), reference_fields(x, sb, channels_first=True))


@pytest.mark.parametrize("n", [1, 5, 10, 19, 50, 84, 100, 160, 210])
@pytest.mark.parametrize(("f", "s"), [(1, 1), (4, 2), (10, 5), (7, 3), (10, 10)])
def test_field_offsets_cover_every_cell(n, f, s):
    if f > n:
        return
    offsets = field_offsets(n, f, s)
    covered = torch.zeros(n, dtype=torch.bool)
    for o in offsets:
        covered[o : o + f] = True
    assert bool(covered.all())
    assert offsets[0] == 0 and offsets[-1] == n - f
    assert all(0 < b - a <= s for a, b in zip(offsets, offsets[1:], strict=False))
    if (n - f) % s == 0:
        assert offsets == list(range(0, n - f + 1, s))  # MDP's positions where it tiles


def test_join_of_unit_fields_is_identity():
    sb = ts.Switchboard((5, 7, 3), 1, 1)
    x = torch.randn(2, 4, 105)
    assert torch.equal(ts.JoinFields()(sb(x)), x)


def test_starts_travel_through_fields():
    sb = ts.Switchboard((6, 6), 3, 3)
    starts = torch.zeros(2, 7, dtype=torch.bool)
    starts[1, 3] = True
    fs = sb.transform_starts(starts)
    assert fs.shape == (2, 4, 7) and bool((fs == starts[:, None]).all())
    assert torch.equal(ts.JoinFields().transform_starts(fs), starts)


def test_shared_weights_equal_sfa_on_stacked_fields():
    """Switchboard -> SFA pools the statistics over positions (MDP's CloneLayer): the same
    fit as SFA on every field as an independent sequence, episode starts included."""
    sb = ts.Switchboard((6, 6), 3, 3)
    x = slow_signals(3, 200, 36)
    starts = torch.zeros(3, 200, dtype=torch.bool)
    starts[:, 0] = True
    starts[1, 80] = True
    stack = nn.Sequential(sb, ts.SFA(4), ts.JoinFields())
    ts.fit(stack, x, episode_starts=starts)
    fields = reference_fields(x, sb)  # (3, 4, 200, 9)
    ref = ts.SFA(4).fit(fields, starts[:, None].expand(3, 4, 200))
    torch.testing.assert_close(stack[1].projection, ref.projection, rtol=1e-9, atol=1e-11)
    torch.testing.assert_close(stack(x), ts.JoinFields()(ref(fields)), rtol=1e-9, atol=1e-10)


def test_field_sfa_equals_one_sfa_per_field():
    sb = ts.Switchboard((8, 8), 4, 2)
    x = slow_signals(2, 300, 64, seed=1)
    x[..., 0] = 3.0  # a constant pixel: only the fields holding it lose a direction
    starts = torch.zeros(2, 300, dtype=torch.bool)
    starts[0, 100] = True
    fields = sb(x)
    layer = ts.FieldSFA(5).fit(fields, sb.transform_starts(starts))
    out = layer(fields)
    assert out.shape == (2, sb.fields, 300, 5)
    for p in range(sb.fields):
        ref = ts.SFA(5).fit(fields[:, p], starts)
        torch.testing.assert_close(layer.projection[p], ref.projection, rtol=1e-8, atol=1e-10)
        torch.testing.assert_close(layer.delta[p], ref.delta, rtol=1e-8, atol=1e-12)
        torch.testing.assert_close(out[:, p], ref(fields[:, p]), rtol=1e-8, atol=1e-9)
        assert int(layer.rank_deficit[p]) == int(ref.rank_deficit)
    assert int(layer.rank_deficit[0]) == 1 and int(layer.rank_deficit[-1]) == 0


def test_field_sfa_chunks_and_float32_products():
    x = ts.Switchboard((6, 6), 3, 3)(slow_signals(4, 120, 36, seed=2))
    whole = ts.FieldSFA(3).fit(x)
    chunked = ts.FieldSFA(3)
    for part in x.split(1, 0):
        chunked.partial_fit(part)
    chunked.finalize()
    torch.testing.assert_close(chunked.projection, whole.projection, rtol=1e-9, atol=1e-11)
    fast = ts.FieldSFA(3, matmul_dtype=torch.float32).fit(x.float())
    corr = torch.nn.functional.cosine_similarity(
        fast(x.float()).double().flatten(0, -2), whole(x).flatten(0, -2), dim=0
    )
    assert float(corr.min()) > 0.9999


def test_field_sfa_rank_rule_and_errors():
    fields = ts.Switchboard((4, 4), 2, 2)(slow_signals(1, 100, 16, seed=3))
    fields[:, 0, :, 1] = fields[:, 0, :, 0]  # field 0 has rank 3 of 4
    with pytest.raises(ValueError, match="FieldSFA: out_features=4 exceeds the usable rank 3"):
        ts.FieldSFA(4).fit(fields)
    assert ts.FieldSFA(4, clip=True).fit(fields).projection.shape == (4, 4, 3)
    const = fields.clone()
    const[:, 2] = 1.0
    with pytest.raises(ValueError, match="FieldSFA: the input of some field is constant"):
        ts.FieldSFA(2).fit(const)
    layer = ts.FieldSFA(2).fit(fields)
    with pytest.raises(ValueError, match="FieldSFA: fitted on 4 fields"):
        layer(fields[:, :3])
    with pytest.raises(ValueError, match=r"FieldSFA: expected \(\.\.\., P, T, D\)"):
        ts.FieldSFA(2).fit(torch.randn(10, 3))
    with pytest.raises(ValueError, match="FieldSFA: chunk has 3 fields"):
        ts.FieldSFA(2).partial_fit(fields).partial_fit(fields[:, :3])


def test_field_sfa_state_dict_round_trip():
    fields = ts.Switchboard((4, 4), 2, 2)(slow_signals(1, 100, 16, seed=4))
    layer = ts.FieldSFA(2).fit(fields)
    fresh = ts.FieldSFA(2)
    fresh.load_state_dict(layer.state_dict())
    assert fresh.fields == 4 and fresh.in_features == 4
    assert torch.equal(fresh(fields), layer(fields))


def test_switchboard_errors():
    with pytest.raises(ArgumentError, match="field"):
        ts.Switchboard((4, 4), 5)
    with pytest.raises(ArgumentError, match="in_grid"):
        ts.Switchboard((4,), 2)
    with pytest.raises(ArgumentError, match="stride"):
        ts.Switchboard((4, 4), 2, 0)
    with pytest.raises(ValueError, match=r"Switchboard: expected \(\.\.\., T, 16\) input"):
        ts.Switchboard((4, 4), 2)(torch.randn(3, 15))
    with pytest.raises(ValueError, match="JoinFields: expected"):
        ts.JoinFields()(torch.randn(3, 4))


def test_hierarchy_fits_streams_and_backpropagates():
    """A two-level network: streamed fit = in-memory fit; the forward is differentiable."""
    x = slow_signals(4, 150, 64, seed=5).float()

    def net() -> nn.Sequential:
        return nn.Sequential(
            ts.Switchboard((8, 8), 4, 2),
            ts.SFA(4, matmul_dtype=torch.float64),
            ts.QuadraticExpansion(),
            ts.SFA(4),
            ts.JoinFields(),
            ts.Switchboard((3, 3, 4), 2, 1),
            ts.FieldSFA(3),
            ts.JoinFields(),
            ts.SFA(2),
        )

    memory = ts.fit(net(), x)
    streamed = ts.fit(net(), lambda: iter(x.split(2, 0)))
    torch.testing.assert_close(streamed(x), memory(x), rtol=1e-4, atol=1e-4)
    xg = x[:1].clone().requires_grad_(True)
    memory(xg).square().sum().backward()
    assert xg.grad is not None and bool(torch.isfinite(xg.grad).all())
    assert float(xg.grad.abs().sum()) > 0


def test_forward_rows_is_forward_in_row_major():
    x = ts.QuadraticExpansion()(slow_signals(2, 200, 6, seed=6).float())  # feature-major
    sfa = ts.SFA(3).fit(x)
    rows = sfa.forward_rows(x)
    assert rows.is_contiguous() and not sfa(x).is_contiguous()
    torch.testing.assert_close(rows, sfa(x))


@pytest.mark.parametrize("layer", [ts.SFA, ts.FieldSFA])
def test_float32_products_drop_their_rounding_null_space(layer):
    """Fewer samples than features: with float32 products the null space comes out at
    ~1e-7 of the largest eigenvalue, not 0; the solve must drop it (solve_tol), not
    whiten it into huge weights."""
    x = slow_signals(1, 60, 90, seed=7).float()[:, None]  # one field: (1, 1, 60, 90)
    fitted = layer(None, clip=True, matmul_dtype=torch.float32).fit(x)
    assert int(fitted.rank_deficit.min()) >= 90 - 59
    y = fitted(x).double()
    assert bool(torch.isfinite(y).all())
    var = y.reshape(-1, y.shape[-1]).var(0, correction=0)
    torch.testing.assert_close(var, torch.ones_like(var), rtol=1e-3, atol=1e-3)


def test_shared_field_sfa_is_sfa_on_per_field_centred_fields():
    """FieldSFA(shared=True): each field's own mean, one projection from the within-field
    statistics = SFA on the fields after centring each field (as independent sequences)."""
    sb = ts.Switchboard((6, 6), 3, 3)
    x = slow_signals(3, 200, 36, seed=8)
    starts = torch.zeros(3, 200, dtype=torch.bool)
    starts[2, 90] = True
    fields = sb(x)
    layer = ts.FieldSFA(4, shared=True).fit(fields, sb.transform_starts(starts))
    centred = fields - fields.mean((0, 2), keepdim=True)
    ref = ts.SFA(4).fit(centred, sb.transform_starts(starts))
    torch.testing.assert_close(layer.projection, ref.projection, rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(layer.delta, ref.delta, rtol=1e-8, atol=1e-12)
    torch.testing.assert_close(layer(fields), ref(centred), rtol=1e-8, atol=1e-9)
    assert layer.mean.shape == (4, 9) and layer.projection.shape == (9, 4)


def test_shared_field_sfa_ignores_codes_of_position():
    """A field-dependent constant (a wall in some fields) is the slowest direction of the
    raw pooled fields (plain SFA after a Switchboard); per-field means remove it."""
    sb = ts.Switchboard((6, 6), 3, 3)
    x = slow_signals(2, 300, 36, seed=9)
    x[..., :3] += 50.0  # the top-left field's first row: a constant 'wall'
    fields = sb(x)
    pooled = ts.SFA(1).fit(fields)
    per_field = ts.FieldSFA(1, shared=True).fit(fields)
    slow = ts.SFA(1).fit(fields - fields.mean((0, 2), keepdim=True))
    assert float(pooled.delta[0]) < 1e-3  # the position code: no temporal change
    torch.testing.assert_close(per_field.delta, slow.delta, rtol=1e-8, atol=1e-12)
    assert float(per_field.delta[0]) > 20 * float(pooled.delta[0])


def test_switchboard_projects_with_per_field_means():
    sb = ts.Switchboard((8, 8), 4, 2)
    x = slow_signals(2, 100, 64, seed=10)
    layer = ts.FieldSFA(3, shared=True).fit(sb(x))
    from torch_sfa.layers.fields import can_project

    assert can_project(sb, layer, x)
    torch.testing.assert_close(sb.project(x, layer), layer(sb(x)), rtol=1e-9, atol=1e-9)
    assert not can_project(sb, ts.FieldSFA(3).fit(sb(x)), x)  # separate weights: no conv


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("block", [10**9, 2000, 50])
def test_field_sfa_blocks_give_the_same_statistics(monkeypatch, shared, block):
    """Blocks of whole fields, or time blocks when one field exceeds the block: the same fit."""
    import torch_sfa.layers.field_sfa as field_sfa

    fields = ts.Switchboard((6, 6), 3, 3)(slow_signals(3, 150, 36, seed=11))
    starts = torch.zeros(3, 4, 150, dtype=torch.bool)
    starts[1, :, 70] = True
    ref = ts.FieldSFA(3, shared=shared).fit(fields, starts)
    monkeypatch.setattr(field_sfa, "_BLOCK_ELEMENTS", block)
    got = ts.FieldSFA(3, shared=shared).fit(fields, starts)
    torch.testing.assert_close(got.projection, ref.projection, rtol=1e-9, atol=1e-11)
    torch.testing.assert_close(got.delta, ref.delta, rtol=1e-9, atol=1e-12)
