"""A cart-pole walk that holds the pole up in some episodes, so the SFA data shows balancing.

Under the plain ``RandomWalk`` the pole falls within a dozen steps or so: the SFA data is
almost all falls, where the angular velocity grows with the angle, and almost none of
it shows the upright pole that a policy must hold, where the two are independent and
the angle changes by a fraction of a pixel. The thesis asks of the SFA-phase policy
that it "include most possible state transitions" (section 3.2); those of a pole that
is being held are among them, and a random force never reaches them. ``BalancingWalk``
is cart-pole's counterpart of Pong's ``AimedWalk``: on a fraction ``aim_prob`` of the
episodes it holds the pole with a fixed linear controller on the true state, pushed by
the random walk's action scaled by ``aim_spread``, so the pole sways and the cart
wanders (a strong push can still tip it over). The other episodes are the random walk's.
"""

from __future__ import annotations

import torch
from torch import Tensor

from torch_sfa.errors import ArgumentError
from torch_sfa.seeding import seeded_generator

from .base import VectorEnv
from .cartpole import CARTPOLE
from .checks import check_dynamics, check_number
from .collect import RandomWalk

#: the balancing controller: action = GAINS . (theta, omega, x, v), in action units (the
#: force is ``max_force`` x action) per rad, rad/s, m and m/s. The discrete LQR gains
#: (Q = diag(1, 0.1, 1, 0.1), R = 1, the Riccati iteration to convergence) of PyBrain's
#: cart-pole with the default params, linearised at the upright pole (Euler steps of
#: ``dt``). All positive: the cart drives under the leaning pole, and towards the side it
#: left from to return.
BALANCE_GAINS = (3.317, 0.872, 0.7, 0.708)


class BalancingWalk:
    """``RandomWalk`` for cart-pole that balances the pole in a fraction of the episodes.

    At every episode start an environment decides with probability ``aim_prob`` to
    balance this episode. While it balances, the action is ``clamp(GAINS . state +
    aim_spread * walk_action, -1, 1)`` (`BALANCE_GAINS`): the controller holds the pole
    and the random walk pushes it. Otherwise it is the random walk's action. The keys are
    those of ``AimedWalk`` (``aim_prob``, ``aim_spread``), so the config's walk settings
    are one set for every task. Holds its own generator.

    Args:
        walk: the `RandomWalk` used while not balancing, and as the push while balancing.
        aim_prob: the share of episodes it balances, in [0, 1].
        aim_spread: the scale of the random walk's push while balancing (0: none).
        aim_lead: must be None (the Pong walks' key; cart-pole has no approaches).
        seed: seed of the per-episode draws.
    """

    def __init__(
        self,
        walk: RandomWalk,
        *,
        aim_prob: float = 0.0,
        aim_spread: float = 1.0,
        aim_lead: float | None = None,
        seed: int | None = None,
    ) -> None:
        check_number("BalancingWalk", "aim_prob", aim_prob, maximum=1.0)
        check_number("BalancingWalk", "aim_spread", aim_spread)
        if aim_lead is not None:  # a walk key of the Pong walks (the config shares the keys)
            raise ArgumentError(
                "BalancingWalk", "aim_lead", aim_lead, "must be null: cart-pole has no approaches"
            )
        self.walk, self.aim_prob, self.aim_spread, self.seed = walk, aim_prob, aim_spread, seed
        self.generator: torch.Generator | None = None
        self.balancing: Tensor | None = None

    def reset(self, num_envs: int, device: torch.device) -> None:
        """No environment balances yet (reseeding if a seed was given)."""
        self.generator = seeded_generator(self.seed, device)
        self.balancing = torch.zeros(num_envs, device=device, dtype=torch.bool)

    def __call__(self, obs: Tensor, env: VectorEnv) -> Tensor:
        check_dynamics("BalancingWalk", env, CARTPOLE, "balances cart-pole's pole")
        action = self.walk(obs, env)
        b, device = env.num_envs, env.device
        if (
            self.balancing is None
            or self.balancing.shape[0] != b
            or self.balancing.device != device
        ):
            self.reset(b, device)
        assert self.balancing is not None
        s = env.state
        draw = torch.rand(b, generator=self.generator, device=device) < self.aim_prob
        self.balancing = torch.where(s.steps == 0, draw, self.balancing)
        g = BALANCE_GAINS
        held = g[0] * s.theta + g[1] * s.omega + g[2] * s.x + g[3] * s.v
        held = (held.to(action.dtype) + self.aim_spread * action).clamp(-1.0, 1.0)
        return torch.where(self.balancing, held, action)
