"""VectorEnv at its edges: half-precision observations, an all-inactive step, and the
final observation of the episodes that ended (issue 12)."""

import pytest
import torch

from torch_sfa.envs import CARTPOLE, PONG, CartPole, Pong, collect

MAKERS = {"pong": lambda **k: Pong(16, 20, **k), "cartpole": lambda **k: CartPole(16, 30, 8, **k)}


def _actions(steps: int, n: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(1)
    return torch.rand(steps, n, generator=g) * 2 - 1


@pytest.mark.parametrize("task", ["pong", "cartpole"])
@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
@pytest.mark.parametrize("reuse", [False, True])
def test_half_precision_obs_are_the_float32_obs_cast(task, dtype, reuse):
    ref = MAKERS[task](seed=0, time_frame=True)
    half = MAKERS[task](seed=0, time_frame=True, dtype=dtype, reuse_buffers=reuse)
    o32, _ = ref.reset()
    o16, _ = half.reset()
    assert o16.dtype == dtype and torch.equal(o16, o32.to(dtype))
    active = torch.arange(16) % 3 != 0
    for t, a in enumerate(_actions(120, 16)):
        mask = active if t % 2 else None
        a = a.to(dtype)  # an action of the half env's dtype, the same value for both
        o32, r32, *_ = ref.step(a.float(), active=mask)
        o16, r16, *_ = half.step(a, active=mask)
        assert o16.dtype == dtype and torch.isfinite(o16).all() and o16.min() >= 0
        assert torch.equal(o16, o32.to(dtype)) and torch.equal(r16, r32)
    assert half.compute_dtype == torch.float32 == half.driving_force.dtype


@pytest.mark.parametrize("task", ["pong", "cartpole"])
@pytest.mark.parametrize("time_frame", [False, True])
def test_step_with_no_active_env_changes_nothing(task, time_frame):
    env = MAKERS[task](seed=2, time_frame=time_frame)
    env.reset()
    obs0, *_ = env.step(torch.ones(16))
    obs0, force0 = obs0.clone(), env.driving_force.clone()
    none = torch.zeros(16, dtype=torch.bool)
    obs, reward, term, trunc, info = env.step(torch.ones(16), active=none)
    assert torch.equal(obs, obs0) and torch.equal(env.driving_force, force0)
    assert not (reward.any() or term.any() or trunc.any() or info["episode_starts"].any())
    assert "final_obs" not in info


@pytest.mark.parametrize("task", ["pong", "cartpole"])
@pytest.mark.parametrize("time_frame", [False, True])
@pytest.mark.parametrize("masked", [False, True])
def test_final_obs_is_the_last_observation_of_the_ended_episode(task, time_frame, masked):
    dynamics = PONG if task == "pong" else CARTPOLE
    env = MAKERS[task](seed=3, time_frame=time_frame, max_steps=25)
    obs, _ = env.reset()
    active = torch.arange(16) % 4 != 1 if masked else None
    ended = quiet = 0
    for a in _actions(80, 16):
        before, prev = env.state, obs[:, 0] if time_frame else obs
        obs, _, term, trunc, info = env.step(a, active=active)
        done = info["episode_starts"]
        if not done.any():
            quiet += 1
            assert not {"final_obs", "_final_obs", "final_driving_force"} & info.keys()
            continue
        ended += 1
        after, *_ = dynamics.step(before, a, env.params)  # the state before the reset
        frame = dynamics.render(after, env.params)
        last = torch.stack((frame, prev), 1) if time_frame else frame
        final, force = info["final_obs"], info["final_driving_force"]
        assert final.shape == obs.shape and torch.equal(info["_final_obs"], done)
        assert torch.equal(final[done], last[done]) and torch.equal(final[~done], obs[~done])
        assert torch.equal(force[done], dynamics.driving_force(after)[done])
        assert torch.equal(force[~done], env.driving_force[~done])
        if time_frame:  # the returned obs starts the next episode: its two frames agree
            assert torch.equal(obs[done, 0], obs[done, 1])
    assert ended > 0 and quiet > 0


@pytest.mark.parametrize("masked", [False, True])
def test_final_obs_off_gives_the_same_steps_without_the_entries(masked):
    on, off = (
        Pong(16, 10, seed=5, max_steps=20),
        Pong(16, 10, seed=5, max_steps=20, final_obs=False),
    )
    on.reset(), off.reset()
    active = torch.arange(16) % 3 != 0 if masked else None
    for a in _actions(60, 16):
        *a_out, a_info = on.step(a, active=active)
        *b_out, b_info = off.step(a, active=active)
        assert all(torch.equal(x, y) for x, y in zip(a_out, b_out, strict=True))
        assert b_info.keys() == {"episode_starts"}
    collect(on, 30, seed=0)  # collect skips the entries while it runs, then restores the flag
    assert on.final_obs and not off.final_obs
