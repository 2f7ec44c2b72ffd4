"""The optimizers at their edges: unrepresentable step sizes and foreign states (issue 12)."""

import math

import pytest
import torch

from torch_sfa.errors import ArgumentError
from torch_sfa.optim import FEM, HillClimber, fem_init


@pytest.mark.parametrize("std", [math.inf, math.nan, 1e-300, 1e200, 0.0, -1.0])
def test_fem_refuses_a_std_whose_variance_is_not_representable(std):
    with pytest.raises(ArgumentError, match="std") as err:
        FEM(torch.zeros(2, 3), std=std)
    assert err.value.owner == "fem_init" and err.value.name == "std"


def test_fem_std_limits_follow_the_dtype():
    fem_init(torch.zeros(3, dtype=torch.float64), std=1e-100)  # fine in float64
    with pytest.raises(ArgumentError, match="float32"):
        fem_init(torch.zeros(3), std=1e-30)  # 1e-60 underflows in float32


@pytest.mark.parametrize("inflation", [math.inf, math.nan, 0.0])
def test_fem_refuses_a_non_finite_inflation(inflation):
    with pytest.raises(ArgumentError, match="inflation"):
        FEM(torch.zeros(3), inflation=inflation)


@pytest.mark.parametrize("make", [FEM, HillClimber])
def test_load_state_dict_refuses_another_search_shape(make):
    saved = make(torch.zeros(3, 4), seed=0).state_dict()
    for other in (torch.zeros(2, 5), torch.zeros(3, 5), torch.zeros(4)):
        target = make(other, seed=1)
        before = target.center.clone()
        with pytest.raises(ValueError, match=r"load_state_dict: 'center' has shape \(3, 4\)"):
            target.load_state_dict(saved)
        assert torch.equal(target.center, before)
    same = make(torch.ones(3, 4), seed=1)
    same.load_state_dict(saved)
    assert torch.equal(same.center, torch.zeros(3, 4))
