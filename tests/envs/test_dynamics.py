"""A task defined here (not in the package) plugs into VectorEnv, collect and rollout."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch
from torch import Tensor

from torch_sfa.envs import (
    PONG,
    AimedWalk,
    Dynamics,
    PongParams,
    RandomWalk,
    VectorEnv,
    collect,
)
from torch_sfa.errors import ArgumentError
from torch_sfa.rl import rollout


@dataclass(frozen=True)
class LineParams:
    width: int = 4
    max_steps: int = 5


@dataclass
class LineState:
    pos: Tensor
    steps: Tensor


def line_reset(params, n, generator, device, dtype) -> LineState:
    """Start at 0; draw (and drop) one number so the env generator advances per reset."""
    torch.rand(n, generator=generator, device=device)
    return LineState(torch.zeros(n, device=device, dtype=dtype), torch.zeros(n, dtype=torch.long))


def line_step(state: LineState, action: Tensor, params: LineParams):
    """Move 0.25 * action; reward = new position; done at 1 (terminated) or max_steps."""
    pos = state.pos + 0.25 * action.clamp(-1, 1)
    steps = state.steps + 1
    terminated = pos >= 1
    truncated = (steps >= params.max_steps) & ~terminated
    return LineState(pos, steps), pos, terminated, truncated


def line_render(state: LineState, params: LineParams, out: Tensor | None = None) -> Tensor:
    """One lit pixel at the position (clamped to the row)."""
    col = (state.pos * (params.width - 1)).round().long().clamp(0, params.width - 1)
    cols = torch.arange(params.width, device=col.device)
    frame = (cols == col[:, None]).to(state.pos.dtype)[:, None, :]
    return frame if out is None else out.copy_(frame)


LINE = Dynamics(
    name="Line",
    params_type=LineParams,
    reset=line_reset,
    step=line_step,
    render=line_render,
    driving_force=lambda s: s.pos[:, None],
    frame_shape=lambda p: (1, p.width),
    driving_force_names=["pos"],
)


def test_custom_dynamics_drive_vector_env_and_collect():
    p = LineParams(width=5, max_steps=3)  # 3 steps of at most 0.25 never reach 1
    env = VectorEnv(LINE, p, 3, seed=0)
    assert env.dynamics is LINE and env.name == "Line"
    assert env.frame_shape == (1, 5) and env.driving_force_names == ("pos",)
    data = collect(env, 12, RandomWalk(seed=1), seed=2)
    assert data.frames.shape == (3, 12, 5) and data.driving_force.shape == (3, 12, 1)
    # every frame is the render of the driving force it was recorded with
    steps = torch.zeros(3, 12, dtype=torch.long)
    state = LineState(data.driving_force[..., 0].reshape(-1), steps.reshape(-1))
    frames = line_render(state, p).reshape(3, 12, 5)
    assert torch.equal(data.frames, frames) and data.frames.sum() == 3 * 12
    assert data.driving_force.unique().numel() > 3  # the walk moves the point
    assert data.episode_starts[:, ::3].all() and data.episode_starts.sum() == 3 * 4
    assert torch.equal(data.driving_force[data.episode_starts], torch.zeros(12, 1))
    assert torch.equal(data.rewards[:, 0], data.driving_force[:, 1, 0])
    again = collect(VectorEnv(LINE, p, 3, seed=0), 12, RandomWalk(seed=1))
    assert torch.equal(again.actions, data.actions)


def test_custom_dynamics_time_frame_and_buffers():
    env = VectorEnv(LINE, None, 2, time_frame=True, reuse_buffers=True, seed=0)
    assert env.params == LineParams() and env.observation_shape == (2, 1, 4)
    obs, info = env.reset()
    assert torch.equal(obs[:, 0], obs[:, 1]) and info["episode_starts"].all()
    obs, *_ = env.step(torch.ones(2))
    assert torch.equal(obs[:, 1], line_render(LineState(torch.zeros(2), None), env.params))
    assert torch.equal(obs[:, 0], line_render(LineState(torch.full((2,), 0.25), None), env.params))


def test_custom_dynamics_in_rollout():
    # bias-only linear policies: constant action b per episode
    b = torch.tensor([[1.0, 0.5], [0.0, -1.0]])
    params = torch.stack((torch.zeros_like(b), b), dim=-1)  # (R, P, k + 1) with k = 1
    env = VectorEnv(LINE, LineParams(max_steps=5), 4, seed=0)
    res = rollout(env, None, params, 10, source="driving_force", seed=3)
    # b = 1 reaches 1 after 4 steps (terminated), the others are truncated at 5
    assert res.lengths.tolist() == [[4, 5], [5, 5]]
    expected = [[0.25 + 0.5 + 0.75 + 1.0, 0.125 * 15], [0.0, -0.25 * 15]]
    assert res.returns.tolist() == expected and res.steps == 5
    frames = rollout(env, None, torch.zeros(2, 2, 5), 3, seed=3)  # (N, 4) frames + bias
    assert frames.lengths.tolist() == [[3, 3], [3, 3]]


def test_dynamics_is_checked():
    with pytest.raises(TypeError, match="params_type must be a dataclass"):
        Dynamics("Bad", dict, line_reset, line_step, line_render, len, len, ())
    with pytest.raises(TypeError, match="dynamics must be a Dynamics"):
        VectorEnv("pong", None, 2)
    with pytest.raises(ArgumentError, match="Line: params must be a LineParams") as err:
        VectorEnv(LINE, PongParams(), 2)
    assert err.value.name == "params"


def test_aimed_walk_needs_the_pong_dynamics():
    with pytest.raises(TypeError, match="AimedWalk.*got Line"):
        collect(VectorEnv(LINE, None, 2, seed=0), 3, AimedWalk(RandomWalk(seed=0)), seed=0)
    collect(VectorEnv(PONG, PongParams(image_size=5), 2, seed=0), 3, AimedWalk(RandomWalk()))
