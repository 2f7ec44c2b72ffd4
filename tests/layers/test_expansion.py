"""PolynomialExpansion order and size against an itertools reference."""

import itertools
from math import comb

import pytest
import torch

from torch_sfa import PolynomialExpansion, QuadraticExpansion


def _reference(x, degree):
    n = x.shape[-1]
    cols = []
    for k in range(1, degree + 1):
        for combo in itertools.combinations_with_replacement(range(n), k):
            col = torch.ones(x.shape[:-1], dtype=x.dtype)
            for i in combo:
                col = col * x[..., i]
            cols.append(col)
    return torch.stack(cols, -1)


@pytest.mark.parametrize("degree", [1, 2, 3])
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_order_and_size(degree, n):
    x = torch.randn(2, 7, n, dtype=torch.float64)
    exp = PolynomialExpansion(degree)
    y = exp(x)
    assert y.shape == (2, 7, comb(n + degree, degree) - 1) == (2, 7, exp.output_size(n))
    torch.testing.assert_close(y, _reference(x, degree), rtol=1e-12, atol=1e-12)


def test_quadratic_order_example():
    y = QuadraticExpansion()(torch.tensor([[2.0, 3.0, 5.0]]))
    assert y.tolist() == [[2.0, 3.0, 5.0, 4.0, 6.0, 10.0, 9.0, 15.0, 25.0]]


def test_grad_path_equals_fast_path_and_is_differentiable():
    x = torch.randn(10, 4, requires_grad=True)
    y = PolynomialExpansion(3)(x)
    with torch.no_grad():
        y_fast = PolynomialExpansion(3)(x)
    torch.testing.assert_close(y, y_fast)
    y.sum().backward()
    assert x.grad is not None and x.grad.shape == x.shape


def test_single_vector_and_dtype():
    y = QuadraticExpansion()(torch.tensor([1.0, 2.0], dtype=torch.float64))
    assert y.dtype == torch.float64 and y.tolist() == [1.0, 2.0, 1.0, 2.0, 4.0]


@pytest.mark.parametrize("degree", [2, 3])
@pytest.mark.parametrize("rows", [1, 7, 300])
def test_gather_path_equals_block_path(degree, rows):
    x = torch.randn(rows, 6, dtype=torch.float64)
    block, gather = PolynomialExpansion(degree), PolynomialExpansion(degree)
    block.gather_below, gather.gather_below = 0, 10**9
    torch.testing.assert_close(gather(x), block(x), rtol=1e-14, atol=1e-14)  # product order
