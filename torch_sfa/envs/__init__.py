"""Batched Pong and cart-pole with anti-aliased torch renderers, and any Gymnasium image
env (ALE Pong among them) behind the same vector-env API.

A task is a ``Dynamics``: a params dataclass plus pure functions on a state dataclass of
``(B,)`` tensors (``pong.step_state``, ``pong.render``, ...), gymnax style. One
``VectorEnv`` drives any of them with the Gymnasium vector API; randomness comes from an
explicit ``torch.Generator``. ``Pong(...)``/``CartPole(...)`` and ``make_env(name, ...)``
(the task registry, ``TASKS``) build one. ``collect`` records the sequences the SFA phase
fits on.
"""

from .action_maps import BoxActions, DiscreteActions
from .aimed_walk import AimedWalk
from .ale_pong import ALE_PONG, AlePong, AlePongParams
from .balancing_walk import BALANCE_GAINS, BalancingWalk
from .base import ENV_OPTIONS, VectorEnv
from .cartpole import CARTPOLE, CartPole, CartPoleState
from .collect import Collected, RandomWalk, collect
from .dynamics import Dynamics
from .gym_task import GymTask
from .gymnasium_env import GymnasiumEnv
from .params import CartPoleParams, PongParams
from .pong import PONG, Pong, PongState
from .registry import TASKS, get_dynamics, make_env, task_names

__all__ = [
    "ALE_PONG",
    "BALANCE_GAINS",
    "CARTPOLE",
    "ENV_OPTIONS",
    "PONG",
    "TASKS",
    "AimedWalk",
    "AlePong",
    "AlePongParams",
    "BalancingWalk",
    "BoxActions",
    "CartPole",
    "CartPoleParams",
    "CartPoleState",
    "Collected",
    "DiscreteActions",
    "Dynamics",
    "GymTask",
    "GymnasiumEnv",
    "Pong",
    "PongParams",
    "PongState",
    "RandomWalk",
    "VectorEnv",
    "collect",
    "get_dynamics",
    "make_env",
    "task_names",
]
