"""state_dict round trips, dtype moves and gradients through fitted layers."""

import pytest
import torch
from torch import nn

from torch_sfa import PCA, SFA, FastICA, NotFittedError, Whitening, fit, sfa_stack

from .conftest import random_walk

pytestmark = pytest.mark.filterwarnings("ignore:FastICA.*converge")

LAYERS = [lambda: SFA(3), lambda: Whitening(3), lambda: PCA(3), lambda: FastICA(3)]


@pytest.mark.parametrize("make", LAYERS)
def test_state_dict_round_trip_into_fresh_layer(make):
    x = random_walk(400, 5, seed=1)
    layer = make().fit(x)
    fresh = make()
    fresh.load_state_dict(layer.state_dict())
    torch.testing.assert_close(fresh(x), layer(x), rtol=0, atol=0)
    assert fresh.in_features == 5


@pytest.mark.parametrize("make", LAYERS)
def test_state_dict_of_other_width_into_fitted_layer_errors(make):
    a = make().fit(random_walk(400, 5, seed=1))
    b = make().fit(random_walk(400, 6, seed=2))
    with pytest.raises(ValueError, match=type(a).__name__ + ".*shape"):
        a.load_state_dict(b.state_dict())


def test_stack_state_dict_round_trip():
    x = torch.rand(2, 300, 16, dtype=torch.float64)
    stack = fit(sfa_stack(layers=2, out_features=4, seed=0), x)
    fresh = sfa_stack(layers=2, out_features=4)
    fresh.load_state_dict(stack.state_dict())
    fresh.eval()
    torch.testing.assert_close(fresh(x), stack(x))


def test_to_dtype_and_reset():
    x = random_walk(400, 4, seed=3)
    sfa = SFA(2).fit(x)
    y = sfa(x)
    sfa32 = sfa.to(torch.float32)
    assert sfa32.projection.dtype == torch.float32
    out = sfa32(x.float())
    assert out.dtype == torch.float32
    torch.testing.assert_close(out.double(), y, atol=1e-4, rtol=0)
    assert sfa.double()(x).dtype == torch.float64
    sfa.reset()
    with pytest.raises(NotFittedError):
        sfa(x)


def test_gradients_reach_a_trainable_layer_before_the_fitted_stack():
    torch.manual_seed(0)
    x = torch.rand(2, 200, 9)
    stack = fit(sfa_stack(layers=2, out_features=4, seed=0), x)
    pre = nn.Linear(9, 9)
    with torch.no_grad():
        pre.weight.copy_(torch.eye(9))
        pre.bias.zero_()
    model = nn.Sequential(pre, stack, nn.Linear(4, 1))
    loss = model(x).pow(2).mean()
    loss.backward()
    assert pre.weight.grad is not None and float(pre.weight.grad.abs().sum()) > 0
    assert all(b.grad is None for b in stack.buffers())


def test_forward_follows_refits_and_loaded_state_despite_its_cache():
    a, b = random_walk(300, 4, seed=1), random_walk(300, 4, seed=2)
    sfa = SFA(2).fit(a)
    y_a = sfa(a.float())  # fills the float32 cache
    sfa.fit(b)
    expect = (b - sfa.mean) @ sfa.projection
    torch.testing.assert_close(sfa(b.float()).double(), expect, atol=1e-4, rtol=0)
    other = SFA(2).fit(a)
    sfa.load_state_dict(other.state_dict())  # in-place copy into the same buffers
    torch.testing.assert_close(sfa(a.float()), y_a, atol=1e-5, rtol=0)
