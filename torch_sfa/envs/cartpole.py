"""PyBrain's cart-pole (thesis section 3.4.1), batched.

State ``(theta, omega, x, v)``: pole angle from upright (positive leans to +x), its
angular velocity, cart position and velocity. Each step applies the force
``max_force * clamp(a, -1, 1)`` (50 N) for one RK4 step of ``dt = 0.02`` s of the
corrected equations of motion (theta-dot squared), without friction.

Reward, thesis equation 3.2, on the state after the step with ``n`` the number of
steps taken including this one:

- 0 if ``|theta| < 0.05`` and ``|x| < 0.05``;
- ``-2 * (max_steps - n)`` if ``|theta| > 0.7`` or ``|x| > 2.4`` (failure: terminated);
- -1 otherwise.

``n >= max_steps`` without failure truncates the episode. Reset: ``theta ~ U[-0.2,
0.2]``, ``x ~ U[-0.5, 0.5]``, velocities 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from .base import VectorEnv
from .dynamics import Dynamics
from .params import CartPoleParams
from .raster import interval_coverage, rotated_rect_strips, strip_coverage

DRIVING_FORCE_NAMES = ("theta", "omega", "x", "v")


@dataclass
class CartPoleState:
    """Batched cart-pole state; every field is ``(B,)``."""

    theta: Tensor
    omega: Tensor
    x: Tensor
    v: Tensor
    steps: Tensor  # int64, steps taken this episode


def reset_state(
    params: CartPoleParams,
    num_envs: int,
    generator: torch.Generator,
    device: torch.device,
    dtype: torch.dtype = torch.float32,
) -> CartPoleState:
    """``theta ~ U[-init_theta, init_theta]``, ``x ~ U[-init_x, init_x]``, at rest."""
    u = torch.rand(2, num_envs, generator=generator, device=device, dtype=torch.float64)
    theta = ((2.0 * u[0] - 1.0) * params.init_theta).to(dtype)
    x = ((2.0 * u[1] - 1.0) * params.init_x).to(dtype)
    zeros = torch.zeros_like(theta)
    steps = torch.zeros(num_envs, device=device, dtype=torch.int64)
    return CartPoleState(theta, zeros, x, zeros.clone(), steps)


def derivatives(
    theta: Tensor, omega: Tensor, v: Tensor, force: Tensor, p: CartPoleParams
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Time derivatives ``(d theta, d omega, d x, d v)`` (PyBrain's ``_derivs``, corrected)."""
    sin, cos = torch.sin(theta), torch.cos(theta)
    mp, total, ell = p.pole_mass, p.pole_mass + p.cart_mass, p.pole_half_length
    omega2 = omega * omega
    alpha = (p.gravity * sin * total - (force + mp * ell * omega2 * sin) * cos) / (
        4.0 / 3.0 * ell * total - mp * ell * cos * cos
    )
    accel = (force - mp * ell * (alpha * cos - omega2 * sin)) / total
    return omega, alpha, v, accel


def rk4(state: CartPoleState, force: Tensor, p: CartPoleParams) -> tuple[Tensor, ...]:
    """One classic RK4 step of ``dt`` with the force held constant."""
    y0 = (state.theta, state.omega, state.x, state.v)
    dt = p.dt

    def f(y: tuple[Tensor, ...]) -> tuple[Tensor, ...]:
        return derivatives(y[0], y[1], y[3], force, p)

    def add(y: tuple[Tensor, ...], k: tuple[Tensor, ...], h: float) -> tuple[Tensor, ...]:
        return tuple(a + h * b for a, b in zip(y, k, strict=True))

    k1 = f(y0)
    k2 = f(add(y0, k1, dt / 2))
    k3 = f(add(y0, k2, dt / 2))
    k4 = f(add(y0, k3, dt))
    return tuple(
        y + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
        for y, a, b, c, d in zip(y0, k1, k2, k3, k4, strict=True)
    )


def reward_and_done(
    theta: Tensor, x: Tensor, steps: Tensor, p: CartPoleParams
) -> tuple[Tensor, Tensor, Tensor]:
    """Equation 3.2 and the end conditions: ``(reward, terminated, truncated)``."""
    centre = (theta.abs() < p.centre_theta) & (x.abs() < p.centre_x)
    failed = (theta.abs() > p.theta_limit) | (x.abs() > p.x_limit)
    penalty = -2.0 * (p.max_steps - steps).to(theta.dtype)
    reward = torch.where(
        centre, torch.zeros_like(theta), torch.where(failed, penalty, -torch.ones_like(theta))
    )
    truncated = (steps >= p.max_steps) & ~failed
    return reward, failed, truncated


def step_state(
    state: CartPoleState, action: Tensor, params: CartPoleParams
) -> tuple[CartPoleState, Tensor, Tensor, Tensor]:
    """One RK4 step under force ``max_force * clamp(a, -1, 1)``; pure."""
    force = params.max_force * action.clamp(-1.0, 1.0)
    theta, omega, x, v = rk4(state, force, params)
    steps = state.steps + 1
    reward, terminated, truncated = reward_and_done(theta, x, steps, params)
    return CartPoleState(theta, omega, x, v, steps), reward, terminated, truncated


def driving_force(state: CartPoleState) -> Tensor:
    """``(B, 4)``: theta, omega, x, v."""
    return torch.stack((state.theta, state.omega, state.x, state.v), dim=1)


def render(state: CartPoleState, params: CartPoleParams, out: Tensor | None = None) -> Tensor:
    """``(B, height, width)`` anti-aliased frames in ``[0, 1]`` (pure).

    The cart is exact rectangle coverage; the pole is a rotated rectangle drawn in
    ``sub_rows`` horizontal strips per pixel row, each exact in x. Cart and pole
    share pixels (the cart's top row) but barely overlap in area, so their coverages
    add (capped at 1); only the pole's corner triangle of area ``w^2 tan|theta| / 8``
    inside the cart counts twice. ``out``: optional ``(B, height, width)`` buffer to fill.
    """
    p = params
    h, w = p.height, p.width
    s = w / (2.0 * p.view_half_width)  # pixels per metre
    device, dtype = state.theta.device, state.theta.dtype
    cx = (state.x + p.view_half_width) * s  # cart centre, pixels
    # pole: base at the middle of the cart top, towards (sin, -cos) in image coordinates
    base_y = torch.full_like(cx, h - p.cart_height * s)
    k = p.strips
    strip_y = (torch.arange(h * k, device=device, dtype=dtype) + 0.5) / k
    lo, hi = rotated_rect_strips(
        cx,
        base_y,
        torch.sin(state.theta),
        -torch.cos(state.theta),
        2.0 * p.pole_half_length * s,
        p.pole_width * s / 2,
        strip_y,
    )
    frames = strip_coverage(lo, hi, w, k)
    # cart: only the bottom rows it touches
    top = h - p.cart_height * s
    r0 = max(0, math.floor(top))
    zero = torch.zeros((), device=device, dtype=dtype)
    cov_y = interval_coverage(zero + (top - r0), zero + (h - r0), h - r0)
    half = p.cart_width * s / 2
    cov_x = interval_coverage(cx - half, cx + half, w)
    bottom = frames[:, r0:, :]
    bottom.add_(cov_y[None, :, None] * cov_x[:, None, :]).clamp_(max=1.0)
    if out is not None:
        return out.copy_(frames)
    return frames


def frame_shape(params: CartPoleParams) -> tuple[int, int]:
    """``(height, width)`` of a frame."""
    return (params.height, params.width)


CARTPOLE = Dynamics(
    name="CartPole",
    params_type=CartPoleParams,
    reset=reset_state,
    step=step_state,
    render=render,
    driving_force=driving_force,
    frame_shape=frame_shape,
    driving_force_names=DRIVING_FORCE_NAMES,
)


def CartPole(
    num_envs: int,
    width: int | None = None,
    height: int | None = None,
    *,
    params: CartPoleParams | None = None,
    **kwargs: Any,
) -> VectorEnv:
    """A ``VectorEnv`` of batched cart-pole with rendered frames as observations.

    ``CartPole(num_envs, width, height, **more CartPoleParams fields, **options)`` or
    ``CartPole(num_envs, params=CartPoleParams(...), **options)``, where ``options`` are
    the ``VectorEnv`` keywords (``time_frame``, ``device``, ``seed``, ``dtype``,
    ``reuse_buffers``, ``final_obs``). Unset fields take the ``CartPoleParams`` defaults;
    a field given next to ``params`` is an error. (A function named like the class it used to be.)
    Action: ``(B,)`` floats, force ``max_force * clamp(a, -1, 1)`` newtons (positive
    pushes to +x).

    Args:
        num_envs: B.
        width: frame width in pixels; None: the `CartPoleParams` default.
        height: frame height in pixels; None: the default.
        params: a whole `CartPoleParams` (not together with a field).
        **kwargs: more `CartPoleParams` fields and the `VectorEnv` options.

    Returns:
        A `VectorEnv`: observations ``(B, height, width)``, driving force ``theta``,
        ``omega``, ``x``, ``v``.

    Raises:
        torch_sfa.errors.ArgumentError: a bad field or option, naming it.

    Examples:
        ```python
        from torch_sfa.envs import CartPole

        env = CartPole(4, width=50, height=10, seed=0)
        obs, info = env.reset()
        assert obs.shape == (4, 10, 50)
        assert env.driving_force_names == ("theta", "omega", "x", "v")
        ```
    """
    given = {"width": width, "height": height}
    fields = {k: v for k, v in given.items() if v is not None}
    return VectorEnv.build(CARTPOLE, num_envs, params, **fields, **kwargs)
