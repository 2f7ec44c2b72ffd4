"""Linear policies evaluated for a batch of parameter vectors at once."""

from __future__ import annotations

from torch import Tensor

__all__ = ["LinearPolicy"]


class LinearPolicy:
    """action = w . features (+ b); parameters are passed in, one vector per episode.

    The parameter layout is ``[w_1 .. w_k, b]`` (``num_params = k + bias``).

    Args:
        in_features: k, the features the policy reads.
        bias: add the bias term b.

    Raises:
        ValueError: ``in_features`` is not an int >= 1.

    Examples:
        ```python
        import torch
        from torch_sfa.rl import LinearPolicy

        policy = LinearPolicy(3)  # num_params == 4
        params = torch.tensor([[1.0, 0.0, -1.0, 0.5]])  # (N, 4): one vector per episode
        features = torch.tensor([[0.2, 9.0, 0.1]])  # (N, 3)
        assert torch.allclose(policy(params, features), torch.tensor([0.6]))
        ```
    """

    def __init__(self, in_features: int, bias: bool = True) -> None:
        if isinstance(in_features, bool) or not isinstance(in_features, int) or in_features < 1:
            raise ValueError(f"LinearPolicy: in_features must be an int >= 1, got {in_features!r}")
        self.in_features = in_features
        self.bias = bool(bias)

    @property
    def num_params(self) -> int:
        return self.in_features + int(self.bias)

    def __call__(self, params: Tensor, features: Tensor) -> Tensor:
        """params (..., num_params), features (..., in_features) -> actions (...)."""
        k, n = self.in_features, self.num_params
        if params.shape[-1:] != (n,):
            raise ValueError(
                f"LinearPolicy: params must have shape (..., {n}), got {tuple(params.shape)}"
            )
        if features.shape[-1:] != (k,) or features.shape[:-1] != params.shape[:-1]:
            raise ValueError(
                f"LinearPolicy: features must have shape {(*params.shape[:-1], k)}, "
                f"got {tuple(features.shape)}"
            )
        params = params.to(features.dtype)
        out = (params[..., :k] * features).sum(-1)
        return out + params[..., k] if self.bias else out

    def __repr__(self) -> str:
        return f"LinearPolicy(in_features={self.in_features}, bias={self.bias})"
