"""The thesis stack with a temporal layer in it (issue 15): frame differences, a time-delay
embedding or an echo-state reservoir, on the frames or on the first SFA's outputs.

Slow features of single frames carry positions, not velocities (docs/results.md: ball
direction and the pole's angular velocity are not linearly in them); a layer that sees
the past lets SFA return features that do.
"""

from __future__ import annotations

from torch import nn

from .errors import ArgumentError
from .layers import SFA, Difference, EchoState, TimeDelay
from .layers.arguments import (
    check_choice,
    check_int,
    check_nonnegative,
    check_positive,
    check_seed,
)
from .layers.noise import Relative
from .stacks import INPUT_NOISE_RELATIVE, INPUT_NOISE_STD, NOISE_RELATIVE, NOISE_STD, sfa_stack

__all__ = ["temporal_sfa_stack", "TEMPORAL", "POSITIONS"]

#: the temporal layers the factory can insert
TEMPORAL = ("none", "difference", "delay", "echo_state")
#: where: on the (noised) input frames, or on the first SFA's outputs
POSITIONS = ("input", "first_sfa")


def temporal_sfa_stack(
    temporal: str = "difference",
    at: str = "input",
    frames: int = 2,
    gap: int = 1,
    units: int = 100,
    spectral_radius: float = 0.9,
    input_scaling: float = 1.0,
    leak_rate: float = 1.0,
    include_input: bool = True,
    layers: int = 5,
    out_features: int = 32,
    noise_std: float = NOISE_STD,
    degree: int = 2,
    noise_relative: Relative | bool = NOISE_RELATIVE,
    seed: int | None = None,
    input_noise_std: float = INPUT_NOISE_STD,
    input_noise_relative: Relative | bool = INPUT_NOISE_RELATIVE,
    matmul_dtype: str = "float32",
) -> nn.Sequential:
    """`sfa_stack` with one temporal layer inserted ``at`` the input (after the input
    Noise, before the first SFA) or after the first SFA (``first_sfa``, on its
    ``out_features`` outputs: the cheap place for a reservoir on large frames; a linear
    ``SFA(out_features)`` then reduces its output before the next quadratic expansion).

    ``temporal``: ``difference`` (`Difference`: [x_t, x_t - x_(t-1)]), ``delay``
    (`TimeDelay(frames, gap)`), ``echo_state`` (`EchoState(units, spectral_radius=...,
    input_scaling=..., leak_rate=..., include_input=...)`, seeded with ``seed + layers``,
    after the Noise seeds ``seed .. seed + layers - 1``), or ``none`` (`sfa_stack` itself).
    The other arguments are `sfa_stack`'s.
    """
    owner = "temporal_sfa_stack"
    temporal = check_choice(owner, "temporal", temporal, TEMPORAL)
    at = check_choice(owner, "at", at, POSITIONS)
    frames = check_int(owner, "frames", frames)
    gap = check_int(owner, "gap", gap)
    units = check_int(owner, "units", units)
    spectral_radius = check_nonnegative(owner, "spectral_radius", spectral_radius)
    input_scaling = check_positive(owner, "input_scaling", input_scaling)
    leak_rate = check_positive(owner, "leak_rate", leak_rate)
    if leak_rate > 1:
        raise ArgumentError(owner, "leak_rate", leak_rate, "must be in (0, 1]")
    layers = check_int(owner, "layers", layers)
    seed = check_seed(owner, "seed", seed)
    stack = sfa_stack(
        layers=layers,
        out_features=out_features,
        noise_std=noise_std,
        degree=degree,
        noise_relative=noise_relative,
        seed=seed,
        input_noise_std=input_noise_std,
        input_noise_relative=input_noise_relative,
        matmul_dtype=matmul_dtype,
    )
    if temporal == "none":
        return stack
    if temporal == "difference":
        layer: nn.Module = Difference("both")
    elif temporal == "delay":
        layer = TimeDelay(frames, gap)
    else:
        layer = EchoState(
            units,
            spectral_radius=spectral_radius,
            input_scaling=input_scaling,
            leak_rate=leak_rate,
            include_input=include_input,
            seed=None if seed is None else seed + layers,
        )
    mods = list(stack)
    if at == "input":
        mods.insert(1, layer)  # the first SFA reduces its output
    else:  # a linear SFA reduces it before the next quadratic expansion
        reduce = SFA(out_features, clip=True, matmul_dtype=stack[1].matmul_dtype)
        mods[2:2] = [layer, reduce]
    return nn.Sequential(*mods)
