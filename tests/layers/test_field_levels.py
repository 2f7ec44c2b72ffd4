"""Whole receptive-field levels in image layout (`torch_sfa.layers.field_levels`): the
same outputs as the layers one by one, in float64 and float32, in blocks, with autograd,
and which layer stacks qualify."""

from __future__ import annotations

import pytest
import torch
from torch import nn

import torch_sfa as ts
from torch_sfa.envs import Pong, collect
from torch_sfa.layers import field_levels
from torch_sfa.layers.expansion import PolynomialExpansion, monomials_along
from torch_sfa.layers.field_levels import match_levels, run_levels


@pytest.fixture(scope="module")
def frames() -> torch.Tensor:
    return collect(Pong(num_envs=6, image_size=20, seed=0), 250, seed=0).frames


def fitted(frames: torch.Tensor, **kwargs) -> ts.HierarchicalSFA:
    """A small stack fitted with float64 products: its per-field means are one image's to
    float64 rounding, so the level path equals the layers to ~1e-10 in float64."""
    settings = {
        "seed": 1,
        "field": 4,
        "stride": 2,
        "top_layers": 2,
        "noise_std": 0.01,
        "matmul_dtype": "float64",
        "weights": "field_means",
    }
    stack = ts.hsfa_stack((20, 20), **(settings | kwargs))
    return ts.fit(stack, frames)


def levels_of(stack: nn.Module, dtype=torch.float32):
    return match_levels(list(stack), 1, dtype)  # layer 0 is the input Noise


def by_layer(stack: nn.Module, end: int, x: torch.Tensor) -> torch.Tensor:
    return nn.Sequential(*list(stack)[1:end])(x)  # no shortcuts at all


@pytest.mark.parametrize("weights", ["field_means", "pooled"])
@pytest.mark.parametrize("cutoff", [4.0, 0.5, None])
def test_levels_equal_the_layers_one_by_one(frames, cutoff, weights):
    stack = fitted(frames, cutoff=cutoff, weights=weights)
    levels = levels_of(stack)
    assert len(levels) == 2  # 20 -> 9 -> 4: both levels chain
    # a pooled SFA's one mean is not one image's fields: the rest is a bias
    assert all((lv.reduce_bias is not None) == (weights == "pooled") for lv in levels)
    end = levels[-1].end
    with torch.no_grad():
        x64 = frames.double()
        torch.testing.assert_close(
            run_levels(levels, x64), by_layer(stack, end, x64), rtol=1e-10, atol=1e-10
        )
        y = run_levels(levels, frames)
        assert y.shape == (6, 250, 4 * 4 * 32)  # leading dims kept, JoinFields' layout
        # float32: rounding before a cut can move a value across it, so 1e-3
        torch.testing.assert_close(y, by_layer(stack, end, frames), rtol=1e-3, atol=1e-3)
        whole = nn.Sequential(*stack)(frames)
        torch.testing.assert_close(stack(frames), whole, rtol=1e-3, atol=1e-3)


@pytest.mark.parametrize("weights", ["field_means", "pooled"])
def test_blocks_of_frames_give_the_same_result(frames, monkeypatch, weights):
    stack = fitted(frames, weights=weights)
    levels = levels_of(stack)
    with torch.no_grad():
        whole = run_levels(levels, frames)
        monkeypatch.setattr(field_levels, "_BLOCK_BYTES", 1)  # one frame per block
        torch.testing.assert_close(run_levels(levels, frames), whole, rtol=0, atol=1e-6)


@pytest.mark.parametrize("weights", ["field_means", "pooled"])
def test_levels_backpropagate_like_the_layers(frames, weights):
    stack = fitted(frames, weights=weights)
    levels = levels_of(stack, torch.float64)
    x = frames[:2, :20].double().requires_grad_(True)
    run_levels(levels, x).square().sum().backward()
    ours = x.grad.clone()
    x.grad = None
    by_layer(stack, levels[-1].end, x).square().sum().backward()
    torch.testing.assert_close(ours, x.grad, rtol=1e-9, atol=1e-9)


def test_time_frames_enter_channels_first(frames):
    pair = torch.cat([frames[:, :-1], frames[:, 1:]], -1)  # (2, H, W) time frames
    stack = ts.fit(
        ts.hsfa_stack(
            (2, 20, 20), seed=0, field=4, stride=2, channels_first=True, matmul_dtype="float64"
        ),
        pair,
    )
    levels = levels_of(stack, torch.float64)
    assert levels and levels[0].switchboard.channels_first
    with torch.no_grad():
        x = pair.double()
        torch.testing.assert_close(
            run_levels(levels, x), by_layer(stack, levels[-1].end, x), rtol=1e-10, atol=1e-10
        )


def test_which_stacks_qualify(frames):
    unfitted = ts.hsfa_stack((20, 20), seed=0, field=4, stride=2)
    assert levels_of(unfitted) == []
    separate = fitted(frames, weights="separate")
    assert levels_of(separate) == []  # per-field weights: the layers' own path
    irregular = fitted(frames, field=6, stride=4)  # (20 - 6) % 4 != 0
    assert levels_of(irregular) == []
    stack = fitted(frames, input_noise_std=0.0, noise_std=0.5)
    assert levels_of(stack.eval())  # Noise is the identity in eval mode
    stack.train()
    assert levels_of(stack) == []  # ... but not while it draws noise
    stack.eval()
    moved = fitted(frames)
    moved[2].mean[0, 10] += 1.0  # cell (2, 2) of field 0, also in fields 1, 9 and 10
    levels = levels_of(moved, torch.float64)  # not one image's fields: the rest is a bias
    assert levels and levels[0].reduce_bias is not None
    with torch.no_grad():
        x = frames.double()
        torch.testing.assert_close(
            run_levels(levels, x), by_layer(moved, levels[-1].end, x), rtol=1e-10, atol=1e-10
        )
    moved[2].mean[0, 10] += 1e6  # a rest too large to fold in float32
    assert levels_of(moved, torch.float64) == []


@pytest.mark.parametrize("weights", ["field_means", "pooled"])
def test_large_means_stay_precise_in_float32(frames, weights):
    """Frames in 0..255 (a camera's scale): the level centres its input by the mean image
    instead of folding the means into a bias, so float32 keeps its precision (pooled: the
    rest of the one mean, a bias of the output's scale)."""
    big = frames * 255.0 + 1000.0
    stack = fitted(big, weights=weights)
    assert not ts.layers.linalg.fold_is_safe(stack[2].mean, stack[2].projection)
    levels = levels_of(stack)
    assert levels
    end = levels[-1].end
    with torch.no_grad():
        exact = by_layer(stack, end, big.double())
        ours = run_levels(levels, big)
        assert float((ours.double() - exact).abs().max()) < 1e-3 * float(exact.abs().max())


@pytest.mark.parametrize("weights", ["field_means", "pooled"])
def test_means_subtracted_from_the_monomials_give_the_same_result(frames, monkeypatch, weights):
    """Where folding the second SFA's per-field means into a bias is unsafe in float32,
    they are subtracted from the block's monomials: the same outputs as the layers one by
    one (float64 always folds)."""
    stack = fitted(frames, weights=weights)
    levels = levels_of(stack)
    calls = []

    def unsafe(mean, projection):
        calls.append(1)
        return False

    monkeypatch.setattr(field_levels, "fold_is_safe", unsafe)
    with torch.no_grad():
        ours = run_levels(levels, frames)
        exact = by_layer(stack, levels[-1].end, frames.double()).float()
    assert len(calls) == len(levels)  # each level took the subtraction
    torch.testing.assert_close(ours, exact, rtol=1e-3, atol=1e-3)


def test_monomials_along_any_dim_match_the_expansion():
    x = torch.randn(5, 4, 3, 2, dtype=torch.float64)  # (N, n, H, W): features at dim 1
    for degree in (2, 3):
        rows = PolynomialExpansion(degree)(x.movedim(1, -1))  # (N, H, W, width)
        torch.testing.assert_close(monomials_along(x, degree, 1).movedim(1, -1), rows)
        out = torch.empty(5, rows.shape[-1], 3, 2, dtype=torch.float64)
        out[:, :4] = x
        result = monomials_along(out[:, :4], degree, 1, out=out)
        assert result.data_ptr() == out.data_ptr()  # written in place
        torch.testing.assert_close(out.movedim(1, -1), rows)
