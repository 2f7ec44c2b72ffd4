import pytest
import torch

from torch_sfa.rl import LinearPolicy


def test_linear_policy_values():
    pol = LinearPolicy(3)
    assert pol.num_params == 4 and LinearPolicy(3, bias=False).num_params == 3
    params = torch.randn(2, 5, 4)
    feats = torch.randn(2, 5, 3)
    expected = torch.einsum("rpk,rpk->rp", params[..., :3], feats) + params[..., 3]
    torch.testing.assert_close(pol(params, feats), expected)
    nob = LinearPolicy(3, bias=False)
    torch.testing.assert_close(nob(params[..., :3], feats), expected - params[..., 3])


def test_linear_policy_bad_shapes():
    pol = LinearPolicy(3)
    with pytest.raises(ValueError, match=r"LinearPolicy: params must have shape \(\.\.\., 4\)"):
        pol(torch.zeros(2, 5, 3), torch.zeros(2, 5, 3))
    with pytest.raises(ValueError, match="LinearPolicy: features must have shape"):
        pol(torch.zeros(2, 5, 4), torch.zeros(2, 4, 3))
    with pytest.raises(ValueError, match="in_features"):
        LinearPolicy(0)
