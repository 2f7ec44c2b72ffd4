"""Batched Pong and cart-pole with anti-aliased torch renderers (issue 3).

Gymnasium-style vector environments whose observations are rendered frames; the
state is a dataclass of ``(B,)`` tensors, physics and rendering are pure functions
(``pong.step_state``, ``pong.render``, ...), randomness comes from an explicit
``torch.Generator``. ``collect`` records the sequences the SFA phase fits on.
"""

from .aimed_walk import AimedWalk
from .base import VectorEnv
from .cartpole import CartPole, CartPoleState
from .collect import Collected, RandomWalk, collect
from .params import CartPoleParams, PongParams
from .pong import Pong, PongState

__all__ = [
    "AimedWalk",
    "CartPole",
    "CartPoleParams",
    "CartPoleState",
    "Collected",
    "Pong",
    "PongParams",
    "PongState",
    "RandomWalk",
    "VectorEnv",
    "collect",
]
