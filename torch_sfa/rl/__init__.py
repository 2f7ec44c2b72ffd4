"""Policies and batched rollouts for direct policy search."""

from .policy import LinearPolicy
from .rollout import RolloutResult, rollout

__all__ = ["LinearPolicy", "RolloutResult", "rollout"]
