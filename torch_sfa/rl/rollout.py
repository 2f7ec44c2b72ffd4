"""Batched policy rollouts: R x P episodes at once, one per parameter vector."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import torch
from torch import Tensor

from .policy import LinearPolicy

__all__ = ["RolloutResult", "rollout"]


class RolloutResult(NamedTuple):
    """What `rollout` returns.

    Attributes:
        returns: ``(R, P)`` total reward of each episode (thesis eq. 2.5).
        lengths: ``(R, P)`` int64 steps taken in each episode.
        steps: ``env.step`` calls made (= the max of ``lengths``).
    """

    returns: Tensor  # (R, P) total reward of each episode (thesis eq. 2.5)
    lengths: Tensor  # (R, P) int64 steps taken in each episode
    steps: int  # env.step calls made (= max of lengths)


def rollout(
    env: Any,
    features: Callable[[Tensor], Tensor] | None,
    params: Tensor,
    max_steps: int,
    *,
    policy: Callable[[Tensor, Tensor], Tensor] | None = None,
    source: str = "frames",
    seed: int | None = None,
    start_groups: Tensor | None = None,
) -> RolloutResult:
    """Run one episode per parameter vector of ``params`` (R, P, n) in ``env``.

    ``env.num_envs`` must be R * P; the env is reset once (with ``seed``). Each step the
    features module maps the flattened observations (N, D) (``source="frames"``) or
    ``env.driving_force`` (N, F) (``source="driving_force"``) to (N, k) under no_grad;
    ``features=None`` is the identity. ``policy`` defaults to ``LinearPolicy(k, bias)``
    with bias inferred from n (k + 1 or k); a custom ``policy(params (M, n), features (M, k))``
    returns (M,) actions for the M active episodes. Finished episodes are frozen with the
    env's ``active`` mask and drop out of the feature and policy computation (the env steps
    only the active ones), so a generation costs what its episodes cost; reward counts only
    while active; stops when all are done or after ``max_steps``.

    Features with state over time (temporal layers: `torch_sfa.layers.temporal`) step once
    per env step: an object with ``begin_episodes(N)`` and ``step(x, rows)`` (e.g.
    ``PolicyFeatures``) gets those calls, an nn.Module holding temporal layers runs through
    `step_layers`; each episode's state starts at the reset and stays with its row.

    Args:
        env: a vector env (`VectorEnv`, `GymnasiumEnv`) with ``num_envs == R * P``.
        features: maps ``(N, D)`` observations (or ``(N, F)`` driving force) to
            ``(N, k)``, e.g. a fitted SFA stack; None: the identity.
        params: ``(R, P, n)`` policy parameters, one vector per episode.
        max_steps: the most steps per episode.
        policy: ``policy(params (M, n), features (M, k)) -> (M,)`` actions; None: a
            `LinearPolicy`.
        source: ``"frames"`` or ``"driving_force"``, what ``features`` reads.
        seed: the env's reset seed.
        start_groups: optional ``(R * P,)`` group ids handed to ``env.reset``: the
            episodes of a group start from the same state (``VectorEnv.reset``).

    Returns:
        A `RolloutResult`.

    Raises:
        ValueError: params not ``(R, P, n)``, ``env.num_envs != R * P``, an unknown
            ``source``, ``max_steps < 1``, or features that are not finite.

    Examples:
        ```python
        import torch
        from torch_sfa.envs import Pong
        from torch_sfa.rl import rollout

        env = Pong(2 * 3, image_size=5, seed=0)  # R=2 searches x P=3 samples
        params = torch.randn(2, 3, 5 + 1)  # a linear policy on the 5-D driving force
        result = rollout(env, None, params, max_steps=100, source="driving_force", seed=0)
        assert result.returns.shape == (2, 3)
        ```
    """
    if params.ndim != 3:
        raise ValueError(f"rollout: params must have shape (R, P, n), got {tuple(params.shape)}")
    R, P, n = params.shape
    N = R * P
    if getattr(env, "num_envs", None) != N:
        raise ValueError(
            f"rollout: env.num_envs must equal R * P = {R} * {P} = {N}, "
            f"got {getattr(env, 'num_envs', None)}"
        )
    if source not in ("frames", "driving_force"):
        raise ValueError(f"rollout: source must be 'frames' or 'driving_force', got {source!r}")
    if isinstance(max_steps, bool) or int(max_steps) < 1:
        raise ValueError(f"rollout: max_steps must be >= 1, got {max_steps}")
    feat = _stepper(features, N)
    device = getattr(env, "device", params.device)
    with torch.no_grad():
        if start_groups is None:
            obs, _ = env.reset(seed=seed)
        else:
            obs, _ = env.reset(seed=seed, start_groups=start_groups)
        active = torch.ones(N, dtype=torch.bool, device=device)
        idx = torch.arange(N, device=device)  # the active episodes
        returns = torch.zeros(N, dtype=torch.float64, device=device)
        lengths = torch.zeros(N, dtype=torch.int64, device=device)
        theta = params.to(device).reshape(N, n)
        steps = 0
        for _ in range(int(max_steps)):
            x = obs.reshape(N, -1) if source == "frames" else env.driving_force
            m = idx.numel()
            # features of the active episodes only
            f = feat(x, None) if m == N else feat(x[idx], idx)
            if f.ndim != 2 or f.shape[0] != m:
                raise ValueError(
                    f"rollout: features must map ({m}, D) to ({m}, k), got {tuple(f.shape)}"
                )
            _check_finite(f, idx, steps)
            if policy is None:
                policy = _default_policy(f.shape[1], n)
            action = torch.zeros(N, dtype=f.dtype, device=device)
            action[idx] = policy(theta if m == N else theta[idx], f).reshape(m).to(f.dtype)
            obs, reward, terminated, truncated, _ = env.step(action, active=active)
            returns += torch.where(active, reward.to(returns.dtype), 0.0)
            lengths += active
            active = active & ~(terminated | truncated)
            steps += 1
            if not bool(active.any()):
                break
            idx = active.nonzero().squeeze(1)
    return RolloutResult(returns.reshape(R, P), lengths.reshape(R, P), steps)


def _check_finite(f: Tensor, idx: Tensor, step: int) -> None:
    """Refuse non-finite features: a policy would turn them into NaN actions."""
    bad = ~torch.isfinite(f).all(1)
    if bool(bad.any()):
        env = int(idx[bad.nonzero()[0, 0]])
        raise ValueError(
            f"rollout: the features are not finite (NaN or inf) at step {step} of env {env}: "
            "the features module diverges on this observation (e.g. a polynomial SFA stack "
            "fitted without input noise, on a frame unlike its training data)"
        )


def _stepper(features: Any, n: int) -> Callable[[Tensor, Tensor | None], Tensor]:
    """``features`` as ``f(x (M, D), rows (M,) | None) -> (M, k)`` for n episodes begun now."""
    if features is None:
        return lambda x, rows: x
    begin = getattr(features, "begin_episodes", None)
    if callable(begin) and callable(getattr(features, "step", None)):
        begin(n)
        return features.step
    if isinstance(features, torch.nn.Module):
        from torch_sfa.layers.temporal import EpisodeStepper

        return EpisodeStepper(features, n)
    return lambda x, rows: features(x)


def _default_policy(k: int, n: int) -> LinearPolicy:
    if n not in (k, k + 1):
        raise ValueError(
            f"rollout: params have n = {n} but a linear policy on {k} features "
            f"needs {k + 1} (with bias) or {k}"
        )
    return LinearPolicy(k, bias=n == k + 1)
