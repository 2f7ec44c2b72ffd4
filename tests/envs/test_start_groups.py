"""``VectorEnv.reset(start_groups=...)``: the envs of a group start from one state, the
state a fresh draw of one env per group gives (common random numbers for a policy search)."""

import dataclasses

import pytest
import torch

from torch_sfa.envs import CartPole, Pong
from torch_sfa.errors import ArgumentError

MAKERS = {
    "pong": lambda n, **k: Pong(n, 20, **k),
    "cartpole": lambda n, **k: CartPole(n, 30, 8, **k),
}
GROUPS = torch.tensor([2, 0, 2, 1, 0, 1])


@pytest.mark.parametrize("task", ["pong", "cartpole"])
def test_groups_start_alike_from_the_states_of_a_fresh_draw(task):
    grouped, fresh = MAKERS[task](6, seed=0), MAKERS[task](3, seed=0)
    obs, info = grouped.reset(seed=7, start_groups=GROUPS)
    ref, _ = fresh.reset(seed=7)
    assert info["episode_starts"].all()
    torch.testing.assert_close(obs, ref[GROUPS], rtol=0, atol=0)
    for f in dataclasses.fields(grouped._state):
        torch.testing.assert_close(
            getattr(grouped._state, f.name), getattr(fresh._state, f.name)[GROUPS], rtol=0, atol=0
        )
    force = fresh.driving_force
    assert not torch.equal(force[0], force[1])  # the groups differ
    torch.testing.assert_close(grouped.driving_force, force[GROUPS], rtol=0, atol=0)
    # the same actions keep a group's envs together, whatever the task draws while stepping
    action = torch.tensor([0.5, -1.0, 0.5, 0.2, -1.0, 0.2])
    for _ in range(5):
        obs, *_ = grouped.step(action)
    for a, b in ((0, 2), (1, 4), (3, 5)):
        torch.testing.assert_close(obs[a], obs[b], rtol=0, atol=0)


def test_without_groups_the_draw_is_unchanged():
    a, b = CartPole(6, 30, 8, seed=0), CartPole(6, 30, 8, seed=0)
    torch.testing.assert_close(a.reset(seed=3)[0], b.reset(seed=3, start_groups=None)[0])
    # one group per env, in order, is the plain reset too
    torch.testing.assert_close(a.reset(seed=3)[0], b.reset(seed=3, start_groups=torch.arange(6))[0])


@pytest.mark.parametrize(
    "groups",
    [torch.zeros(5, dtype=torch.long), torch.zeros(6), torch.tensor([0, 1, 2, 3, 4, 6]), -GROUPS],
)
def test_bad_groups_are_refused_naming_the_argument(groups):
    env = CartPole(6, 30, 8, seed=0)
    with pytest.raises(ArgumentError, match="start_groups"):
        env.reset(seed=0, start_groups=groups)
