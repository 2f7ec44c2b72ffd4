"""`Columns`: a fixed subset of the features, in the order given."""

from __future__ import annotations

import pytest
import torch

from torch_sfa.errors import ArgumentError
from torch_sfa.layers import Columns


def test_columns_pick_the_features_in_order_and_keep_leading_dims():
    x = torch.arange(2 * 3 * 5, dtype=torch.float64).reshape(2, 3, 5)
    y = Columns([4, 0, 1])(x)
    assert y.shape == (2, 3, 3)
    assert torch.equal(y, torch.stack([x[..., 4], x[..., 0], x[..., 1]], dim=-1))


def test_columns_are_differentiable_and_saved():
    x = torch.randn(7, 5, requires_grad=True)
    Columns([1, 3])(x).sum().backward()
    assert torch.equal(x.grad, torch.tensor([0.0, 1, 0, 1, 0]).expand(7, 5))
    state = Columns([1, 3]).state_dict()
    loaded = Columns([0, 2])
    loaded.load_state_dict(state)
    assert loaded.indices.tolist() == [1, 3]
    with pytest.raises(ValueError, match="index 3 needs at least 4"):  # the loaded indices
        loaded(torch.zeros(2, 3))


@pytest.mark.parametrize("indices", [[], [0, 0], [-1], [1.0], [True]])
def test_bad_indices_name_the_layer(indices):
    with pytest.raises(ArgumentError) as err:
        Columns(indices)
    assert (err.value.owner, err.value.name) == ("Columns", "indices")


def test_too_few_features_is_a_clear_error():
    with pytest.raises(ValueError, match=r"Columns: index 4 needs at least 5 features"):
        Columns([0, 4])(torch.zeros(3, 4))
