"""Atari Pong from the Arcade Learning Environment (``ale-py``, which ships the ROM), as the
registry task ``ale_pong``: the standard Atari preprocessing, the playfield cropped, the
driving force read from the console's RAM.

The frame: ALE's 210 x 160 grayscale screen (luminance, ``obs_type="grayscale"``), rows
34-193 kept (``PLAYFIELD``: between the white walls; the score above is left out), so the
playfield is 160 x 160 at full resolution; ``image_size`` resizes it with antialiasing
(the synthetic Pong's key). Agent steps of 4 emulator frames, each frame the max of the last two
(``MaxAndSkipObservation``: Pong's sprites flicker), sticky actions with probability 0.25
(ALE v5's default, Machado et al. 2018), the env's own frame skip set to 1.

The driving force, from RAM (the annotations of AtariARI, Anand et al. 2019, "Unsupervised
State Representation Learning in Atari"; checked against the frames in
tests/envs/test_ale_pong.py): ``ball_x`` = RAM[49], ``ball_y`` = RAM[54], ``paddle_y`` =
RAM[51] (the player's, green, right), ``opponent_y`` = RAM[50] (left). In screen pixels the
ball's centre is about (RAM[49] - 48, RAM[54] - 13). Between points the ball is out of
play and RAM[54] is 0; ``ball_in_play`` (1 while RAM[54] > 0) says when ``ball_x`` and
``ball_y`` are a position.

Actions: ``DiscreteActions((3, 0, 2))``: a < -1/3 LEFT (3, the paddle goes down), the
middle NOOP, a > 1/3 RIGHT (2, up). Reward: the game score (+1 per point won, -1 lost).
An episode is a game to 21 points; ``max_steps`` shortens it (truncation) for the
fitness of an RL search (docs/results.md says which).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from torch_sfa.layers.arguments import check_choice

from .action_maps import DiscreteActions
from .checks import check_int, check_number
from .gym_task import GymTask
from .gymnasium_env import RESIZE_MODES, VECTORIZATIONS

GAME = "ALE/Pong-v5"
#: (top, left, height, width) of the playfield in ALE's 210 x 160 screen
PLAYFIELD = (34, 0, 160, 160)
#: RAM indices (AtariARI's Pong annotations)
RAM = {"ball_x": 49, "ball_y": 54, "paddle_y": 51, "opponent_y": 50}
DRIVING_FORCE_NAMES = ("ball_x", "ball_y", "paddle_y", "opponent_y", "ball_in_play")
#: LEFT (down), NOOP, RIGHT (up) in ALE's minimal Pong action set
ACTIONS = (3, 0, 2)
#: the player's paddle RAM y (its top) minus the ball's RAM y where the ball meets the
#: paddle's middle (measured on frames: top row = RAM[51] - 48, 16 rows; ball row =
#: RAM[54] - 47); and about the pixels an agent step moves the paddle, over 3
PADDLE_TO_BALL = 7.0
PIXELS_PER_ACTION = 10.0
#: the ball's RAM x where it turns at the player's paddle face, and its RAM y where it
#: turns at the top and bottom walls (the most frequent turning values over 12,000 agent
#: steps of a walk that returns every ball; the ball moves 4 x units per agent step)
PADDLE_FACE_X = 189.0
WALLS_Y = (46.0, 205.0)


@dataclass(frozen=True)
class AlePongParams:
    """ALE Pong settings (every field a ``task.<key>`` of ``task=ale_pong``).

    ``image_size``: pixels per side of the square frame (None: the playfield's 160);
    ``frame_skip`` (emulator frames per agent step) with ``max_pool`` over its last two;
    ``sticky``: ALE's ``repeat_action_probability``; ``max_steps``: agent steps per episode
    (None: the whole game, up to ALE's 108,000 emulator frames); ``vectorization``:
    "sync" or "async" (Gymnasium's vector envs); ``resize_mode``: how the playfield is
    brought to ``image_size`` (`GymnasiumEnv`'s: bilinear, area or max)."""

    image_size: int | None = None
    frame_skip: int = 4
    max_pool: bool = True
    sticky: float = 0.25
    max_steps: int | None = None
    vectorization: str = "sync"
    resize_mode: str = "bilinear"

    def __post_init__(self) -> None:
        own = "AlePongParams"
        if self.image_size is not None:
            check_int(own, "image_size", self.image_size, 4)
        check_int(own, "frame_skip", self.frame_skip, 1)
        check_number(own, "sticky", self.sticky, maximum=1.0)
        if self.max_steps is not None:
            check_int(own, "max_steps", self.max_steps, 1)
        check_choice(own, "vectorization", self.vectorization, VECTORIZATIONS)
        check_choice(own, "resize_mode", self.resize_mode, RESIZE_MODES)


def frame_shape(params: AlePongParams) -> tuple[int, int]:
    """``(H, W)`` of a frame."""
    side = params.image_size or PLAYFIELD[2]
    return (side, side)


def ram_driving_force(env: Any) -> Sequence[float]:
    """The driving force of one ALE Pong env (``env.unwrapped``) from its RAM."""
    ram = env.ale.getRAM()
    values = [float(ram[RAM[name]]) for name in DRIVING_FORCE_NAMES[:4]]
    return [*values, float(ram[RAM["ball_y"]] > 0)]


def missing() -> str | None:
    """Why ALE Pong cannot run here, or None."""
    try:
        import ale_py  # noqa: F401
        import gymnasium  # noqa: F401
    except ImportError:
        return 'ALE Pong needs the atari extra: pip install -e ".[atari]"'
    return None


def _register() -> None:
    import ale_py
    import gymnasium

    gymnasium.register_envs(ale_py)


def make(params: AlePongParams, num_envs: int, **options: Any) -> Any:
    """``num_envs`` ALE Pong envs as a ``GymnasiumEnv`` (options: ``VectorEnv``'s)."""
    why = missing()
    if why is not None:
        raise ImportError(why)
    _register()
    from .gymnasium_env import GymnasiumEnv

    kwargs = {"frameskip": 1, "repeat_action_probability": params.sticky, "obs_type": "grayscale"}
    shape = frame_shape(params)
    env = GymnasiumEnv(
        GAME,
        num_envs,
        env_kwargs=kwargs,
        driving_force=ram_driving_force,
        driving_force_names=DRIVING_FORCE_NAMES,
        actions=DiscreteActions(ACTIONS),
        crop=PLAYFIELD,
        resize=None if shape == PLAYFIELD[2:] else shape,
        frame_skip=params.frame_skip,
        max_pool=params.max_pool,
        max_steps=params.max_steps,
        vectorization=params.vectorization,
        resize_mode=params.resize_mode,
        name="ALE Pong",
        **options,
    )
    env.params = params
    return env


def AlePong(num_envs: int, params: AlePongParams | None = None, **kwargs: Any) -> Any:
    """``num_envs`` ALE Pong envs; keywords are ``AlePongParams`` fields or env options
    (``make_env("ale_pong", ...)``).

    Returns:
        A `GymnasiumEnv` of the playfield (``task=ale_pong``): the RAM driving force
        ``ball_x``, ``ball_y``, ``paddle_y``, ``opponent_y``, ``ball_in_play``, actions
        down / no-op / up. Needs the ``atari`` extra.
    """
    from .registry import make_env

    return make_env(ALE_PONG, num_envs, params, **kwargs)


def _aimed_walk(walk: Any, **kwargs: Any) -> Any:
    from .ale_aimed_walk import AleAimedWalk

    return AleAimedWalk(walk, **kwargs)


ALE_PONG = GymTask(
    name="ALE Pong",
    params_type=AlePongParams,
    make=make,
    frame_shape=frame_shape,
    driving_force_names=DRIVING_FORCE_NAMES,
    missing=missing,
    aimed_walk=_aimed_walk,
)

__all__ = ["ALE_PONG", "AlePong", "AlePongParams"]
