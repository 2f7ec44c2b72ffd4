"""One-player Pong against three walls (thesis section 3.4.2), batched.

Rules (each step, in this order):

1. The paddle moves ``paddle_speed * clamp(a, -1, 1)`` units along y and is clamped
   between the top and bottom walls.
2. The ball moves ``ball_speed`` units along its unit direction ``dir``. On the top,
   bottom and right walls it reflects exactly (angle in = angle out): the part of
   the step past the wall is mirrored back, so the ball never leaves the field.
3. When the ball's left edge reaches the paddle's face (centre x = ``paddle_width +
   ball_radius``) during the step, it is a hit iff at that instant
   ``|ball_y - paddle_y| <= paddle_length / 2 + ball_radius`` (the ball touches the
   paddle, corners included), using the paddle's position after this step's move.
   A hit reflects the ball like a wall (the thesis does not change the angle at the
   paddle) and gives reward 1. A miss terminates the episode (reward 0).
4. The episode terminates on the ``max_bounces``-th hit (default 10, rewarded, so the
   maximum return is 10) and is truncated at ``max_steps`` steps.

Reset (thesis): ball at (50, 50), paddle at 50, ``dir = normalize(-1, tan(alpha))``
with ``alpha ~ U[-max_angle, max_angle]`` (70 degrees), so the ball first heads to the
paddle. Driving force: ``(ball_x, ball_y, dir_x, dir_y, paddle_y)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from .base import VectorEnv
from .dynamics import Dynamics
from .params import PongParams
from .raster import disc_patch, interval_coverage, paste_add

DRIVING_FORCE_NAMES = ("ball_x", "ball_y", "dir_x", "dir_y", "paddle_y")


@dataclass
class PongState:
    """Batched Pong state; every field is ``(B,)``. Lengths in field units (0..100)."""

    ball_x: Tensor
    ball_y: Tensor
    dir_x: Tensor
    dir_y: Tensor
    paddle_y: Tensor
    bounces: Tensor  # int64, hits so far this episode
    steps: Tensor  # int64, steps taken this episode


def reset_state(
    params: PongParams,
    num_envs: int,
    generator: torch.Generator,
    device: torch.device,
    dtype: torch.dtype = torch.float32,
) -> PongState:
    """Fresh episodes: ball at (50, 50) heading left at a random angle, paddle at 50."""
    u = torch.rand(num_envs, generator=generator, device=device, dtype=torch.float64)
    alpha = (2.0 * u - 1.0) * math.radians(params.max_angle_deg)
    half = params.field_size / 2
    full = torch.full((num_envs,), half, device=device, dtype=dtype)
    zeros = torch.zeros(num_envs, device=device, dtype=torch.int64)
    return PongState(
        ball_x=full,
        ball_y=full.clone(),
        dir_x=(-torch.cos(alpha)).to(dtype),  # normalize(-1, tan a) = (-cos a, sin a)
        dir_y=torch.sin(alpha).to(dtype),
        paddle_y=full.clone(),
        bounces=zeros,
        steps=zeros.clone(),
    )


def fold(u: Tensor, lo: float, hi: float) -> tuple[Tensor, Tensor]:
    """Reflect the unfolded coordinate ``u`` into ``[lo, hi]`` (any number of bounces).

    Returns ``(position, flipped)``; ``flipped`` says whether the direction is reversed
    (an odd number of reflections).
    """
    span = hi - lo
    m = torch.remainder(u - lo, 2.0 * span)
    flipped = m > span  # exactly at a wall: not yet reflected (as the x walls)
    return torch.where(flipped, lo + 2.0 * span - m, lo + m), flipped


def step_state(
    state: PongState, action: Tensor, params: PongParams
) -> tuple[PongState, Tensor, Tensor, Tensor]:
    """One step of the rules in the module docstring; pure.

    Returns ``(state, reward, terminated, truncated)``. A missed ball is left past the
    paddle face (the env resets it in the same step).
    """
    p = params
    paddle_y = (state.paddle_y + p.paddle_speed * action.clamp(-1.0, 1.0)).clamp_(
        p.paddle_min, p.paddle_max
    )
    vx = state.dir_x * p.ball_speed
    vy = state.dir_y * p.ball_speed
    y, flip_y = fold(state.ball_y + vy, p.y_min, p.y_max)
    ux = state.ball_x + vx
    right = ux > p.x_max
    cross = ux < p.x_paddle
    # the ball's y at the instant it reaches the paddle face (read only where it crosses)
    y_hit = intercept_y(state, p)
    hit = cross & ((y_hit - paddle_y).abs() <= p.paddle_length / 2 + p.ball_radius)
    x = torch.where(right, 2.0 * p.x_max - ux, ux)
    x = torch.where(hit, 2.0 * p.x_paddle - ux, x)
    dir_x = torch.where(right | hit, -state.dir_x, state.dir_x)
    dir_y = torch.where(flip_y, -state.dir_y, state.dir_y)
    bounces = state.bounces + hit
    steps = state.steps + 1
    terminated = (cross & ~hit) | (bounces >= p.max_bounces)
    truncated = (steps >= p.max_steps) & ~terminated
    new = PongState(x, y, dir_x, dir_y, paddle_y, bounces, steps)
    return new, hit.to(state.ball_x.dtype), terminated, truncated


def intercept_y(state: PongState, params: PongParams) -> Tensor:
    """``(B,)``: the ball's y when its centre next reaches the paddle face, if no paddle moves.

    A ball heading left gets there directly; one heading right first reflects on the
    right wall. Top and bottom walls reflect on the way (``fold``). ``step_state`` decides
    hits with it, so a paddle centred here hits the ball.
    """
    vy = state.dir_y * params.ball_speed
    y, _ = fold(state.ball_y + steps_to_face(state, params) * vy, params.y_min, params.y_max)
    return y


def steps_to_face(state: PongState, params: PongParams) -> Tensor:
    """``(B,)``: the steps until the ball's centre next reaches the paddle face (directly when
    heading left, else after the right wall), if no paddle moves."""
    p = params
    vx = state.dir_x * p.ball_speed
    to_face = state.ball_x - p.x_paddle
    path_x = torch.where(vx < 0, to_face, 2.0 * (p.x_max - p.x_paddle) - to_face)
    return path_x / vx.abs().clamp(min=1e-9)


def driving_force(state: PongState) -> Tensor:
    """``(B, 5)``: ball_x, ball_y, dir_x, dir_y, paddle_y."""
    return torch.stack(
        (state.ball_x, state.ball_y, state.dir_x, state.dir_y, state.paddle_y), dim=1
    )


@functools.lru_cache(maxsize=32)
def background(params: PongParams, device: torch.device, dtype: torch.dtype) -> Tensor:
    """``(N, N)`` exact coverage of the three walls: one minus the open field's coverage.

    Cached per (params, device, dtype); treat the result as read-only.
    """
    n = params.image_size
    s = n / params.field_size
    w = params.wall_width * s
    zero = torch.zeros((), device=device, dtype=dtype)
    cov_y = interval_coverage(zero + w, zero + (n - w), n)
    cov_x = interval_coverage(zero, zero + (n - w), n)
    return 1.0 - cov_y[:, None] * cov_x[None, :]


def render(state: PongState, params: PongParams, out: Tensor | None = None) -> Tensor:
    """``(B, N, N)`` anti-aliased frames in ``[0, 1]``: walls, paddle, ball (pure).

    Walls and paddle are exact rectangle coverage; the ball is a disc drawn on a small
    patch with exact total area (see ``raster.disc_patch``). The shapes never overlap
    in the field, so their coverages add. ``out``: an optional contiguous ``(B, N, N)``
    buffer to overwrite and return (saves the allocation: fresh large tensors cost
    page faults, about as much as drawing).
    """
    p = params
    n = p.image_size
    s = n / p.field_size
    device, dtype = state.ball_x.device, state.ball_x.dtype
    bg = background(p, device, dtype)
    # walls + paddle in one contiguous pass: bg + cov_y (B, N, 1) * cov_x (N,), where
    # cov_x is the paddle's column coverage (zero beyond its first columns)
    cols = min(n, math.ceil(p.paddle_width * s))
    zero = torch.zeros((), device=device, dtype=dtype)
    cov_x = interval_coverage(zero, zero + p.paddle_width * s, n)
    half = p.paddle_length / 2
    cov_y = interval_coverage((state.paddle_y - half) * s, (state.paddle_y + half) * s, n)
    if out is None:
        frames = torch.addcmul(bg, cov_y[:, :, None], cov_x)
    else:
        frames = torch.addcmul(bg, cov_y[:, :, None], cov_x, out=out)
    # paddle and walls share pixels only in the wall rows: remove rounding above 1
    wall = min(n, math.ceil(p.wall_width * s))
    frames[:, :wall, :cols].clamp_(max=1.0)
    frames[:, n - wall :, :cols].clamp_(max=1.0)
    # ball
    r = p.ball_radius * s
    values, index = disc_patch(state.ball_x * s, state.ball_y * s, r, n, n, p.ball_strips)
    frames = paste_add(frames, values, index)
    if p.court_brightness:  # open court b, shapes and walls 1: v -> b + (1 - b) v
        frames.mul_(1.0 - p.court_brightness).add_(p.court_brightness)
    if p.camera_x or p.camera_y:
        frames = move_camera(frames, p.camera_y, p.camera_x)
    return frames


def move_camera(frames: Tensor, dy: int, dx: int) -> Tensor:
    """``frames`` (B, N, N) with the picture moved down ``dy`` and right ``dx`` whole pixels
    (negative: up / left), in place; the uncovered pixels become 0."""
    n = frames.shape[-1]
    moved = torch.zeros_like(frames)
    moved[:, max(dy, 0) : n + min(dy, 0), max(dx, 0) : n + min(dx, 0)] = frames[
        :, max(-dy, 0) : n - max(dy, 0), max(-dx, 0) : n - max(dx, 0)
    ]
    return frames.copy_(moved)


def frame_shape(params: PongParams) -> tuple[int, int]:
    """``(image_size, image_size)``: the whole square field is the image."""
    return (params.image_size, params.image_size)


PONG = Dynamics(
    name="Pong",
    params_type=PongParams,
    reset=reset_state,
    step=step_state,
    render=render,
    driving_force=driving_force,
    frame_shape=frame_shape,
    driving_force_names=DRIVING_FORCE_NAMES,
)


def Pong(
    num_envs: int,
    image_size: int | None = None,
    paddle_speed: float | None = None,
    *,
    params: PongParams | None = None,
    **kwargs: Any,
) -> VectorEnv:
    """A ``VectorEnv`` of batched one-player Pong with rendered frames as observations.

    ``Pong(num_envs, image_size, paddle_speed, **more PongParams fields, **options)`` or
    ``Pong(num_envs, params=PongParams(...), **options)``, where ``options`` are the
    ``VectorEnv`` keywords (``time_frame``, ``device``, ``seed``, ``dtype``,
    ``reuse_buffers``, ``final_obs``). Unset fields take the ``PongParams`` defaults; a
    field given next to ``params`` is an error. (A function named like the class it used to be.)
    Action: ``(B,)`` floats, paddle velocity ``paddle_speed * clamp(a, -1, 1)`` units per
    step (positive = down).

    Args:
        num_envs: environments stepped side by side (B).
        image_size: frame side in pixels (`PongParams.image_size`).
        paddle_speed: 15 = the thesis's Pong easy, 5 = Pong hard.
        params: a whole `PongParams` instead of fields.
        **kwargs: other `PongParams` fields (``ball_speed``, ``camera_x``, ...) and the
            `VectorEnv` options.

    Returns:
        A `VectorEnv`: ``reset(seed)`` and ``step(action, active=None)`` give frames
        ``(B, N, N)`` in [0, 1]; ``driving_force`` is ``(B, 5)`` (ball_x, ball_y, dir_x,
        dir_y, paddle_y).

    Raises:
        torch_sfa.errors.ArgumentError: a bad params field or option, naming it.

    Examples:
        ```python
        import torch
        from torch_sfa.envs import Pong

        env = Pong(4, image_size=10, paddle_speed=15.0, seed=0)
        frames, info = env.reset(seed=0)
        frames, reward, terminated, truncated, info = env.step(torch.zeros(4))
        assert frames.shape == (4, 10, 10)
        ```
    """
    given = {"image_size": image_size, "paddle_speed": paddle_speed}
    fields = {k: v for k, v in given.items() if v is not None}
    return VectorEnv.build(PONG, num_envs, params, **fields, **kwargs)
