"""Parameter dataclasses for the environments (plain fields, so Hydra can fill them).

Each ``__post_init__`` validates its fields and raises ``ArgumentError`` (a
``ValueError``) naming the field, the most relevant one for a rule that ties several, so
a bad config fails at construction rather than deep inside a step. Floats must be finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from torch_sfa.errors import ArgumentError

from .checks import check_int, check_number


@dataclass(frozen=True)
class PongParams:
    """Geometry and speeds of one-player Pong (thesis section 3.4.2). Lengths in field units.

    The field is ``100 x 100`` units, x to the right and y down (image rows). The
    paddle sits on the left edge (``x in [0, paddle_width]``); walls of thickness
    ``wall_width`` line the top, bottom and right edges and are drawn, so they are the
    constant border pixels of the thesis. The whole field is the image.

    ``camera_x``, ``camera_y`` and ``court_brightness`` change only the picture, not the
    game (a drifting task, ``task.drift``, changes them mid-run): the camera moved by whole
    pixels, a grey open court.

    Attributes:
        image_size: frame side in pixels (>= 3).
        paddle_speed: paddle units per step at action 1.
        ball_speed: ball units per step (below the court length).
        paddle_length, paddle_width, ball_radius, wall_width: sizes in field units.
        max_steps: steps before an episode is truncated.
        max_bounces: hits that end an episode (rewarded).
        max_angle_deg: the largest start angle (< 90).
        ball_strips: strips per pixel row the ball is drawn with.
        camera_x, camera_y: whole pixels the picture is moved (|shift| < image_size).
        court_brightness: grey level of the open court, in [0, 1).

    Raises:
        torch_sfa.errors.ArgumentError: on construction, for a field out of range.

    Speeds are per step and in percent of the field height (= units): the thesis's
    "Pong hard" has ``paddle_speed = 5``, "Pong easy" ``15``. The ball moves
    ``ball_speed = 10`` units per step, between the two: a rally (paddle to the right
    wall and back) takes 17 to 49 steps depending on the angle, the paddle's range is
    70 units, so at speed 5 the paddle can reach every ball if it moves early
    (anticipation), but the ball's y speed (up to 10 sin 70 deg = 9.4) outruns it
    when it just follows the ball.
    """

    image_size: int = 10
    paddle_speed: float = 15.0
    ball_speed: float = 10.0
    paddle_length: float = 20.0
    paddle_width: float = 5.0
    ball_radius: float = 3.0
    wall_width: float = 5.0
    max_steps: int = 1000
    max_bounces: int = 10
    max_angle_deg: float = 70.0
    ball_strips: int = 4  # strips per pixel row the ball is drawn with (raster.disc_patch)
    camera_x: int = 0  # the picture moved right by this many pixels (left: negative)
    camera_y: int = 0  # ... and down; pixels the field no longer covers are 0
    court_brightness: float = 0.0  # grey level of the open court (the shapes stay 1)

    field_size = 100.0

    def __post_init__(self) -> None:
        own = "PongParams"
        check_int(own, "image_size", self.image_size, 3)
        check_int(own, "max_steps", self.max_steps, 1)
        check_int(own, "max_bounces", self.max_bounces, 1)
        check_number(own, "paddle_speed", self.paddle_speed)
        check_number(own, "ball_speed", self.ball_speed, positive=True)
        for name in ("paddle_length", "paddle_width", "ball_radius"):
            check_number(own, name, getattr(self, name), positive=True)
        check_number(own, "wall_width", self.wall_width)
        check_number(own, "max_angle_deg", self.max_angle_deg)
        if self.max_angle_deg >= 90:
            raise ArgumentError(own, "max_angle_deg", self.max_angle_deg, "must be < 90")
        check_int(own, "ball_strips", self.ball_strips, 1)
        for name in ("camera_x", "camera_y"):
            shift = getattr(self, name)
            if (
                isinstance(shift, bool)
                or not isinstance(shift, int)
                or abs(shift) >= self.image_size
            ):
                why = f"must be an int with |shift| < image_size ({self.image_size})"
                raise ArgumentError(own, name, shift, why)
        check_number(own, "court_brightness", self.court_brightness)
        if not 0 <= self.court_brightness < 1:
            why = "must be in [0, 1)"
            raise ArgumentError(own, "court_brightness", self.court_brightness, why)
        room = self.field_size - 2 * self.wall_width
        if self.paddle_length > room:
            why = f"does not fit the field between the walls ({room:g} units)"
            raise ArgumentError(own, "paddle_length", self.paddle_length, why)
        span_x = self.x_max - self.x_paddle
        span_y = self.y_max - self.y_min
        if min(span_x, span_y) <= 0:
            why = "is too large: the ball does not fit the field"
            raise ArgumentError(own, "ball_radius", self.ball_radius, why)
        if self.ball_speed >= span_x:
            why = f"must be below the court length {span_x:g}"
            raise ArgumentError(own, "ball_speed", self.ball_speed, why)

    @property
    def x_paddle(self) -> float:
        """Ball-centre x at which the ball touches the paddle plane."""
        return self.paddle_width + self.ball_radius

    @property
    def x_max(self) -> float:
        """Ball-centre x at which the ball touches the right wall."""
        return self.field_size - self.wall_width - self.ball_radius

    @property
    def y_min(self) -> float:
        return self.wall_width + self.ball_radius

    @property
    def y_max(self) -> float:
        return self.field_size - self.wall_width - self.ball_radius

    @property
    def paddle_min(self) -> float:
        """Lowest paddle-centre y (the paddle stays between the walls)."""
        return self.wall_width + self.paddle_length / 2

    @property
    def paddle_max(self) -> float:
        return self.field_size - self.wall_width - self.paddle_length / 2


@dataclass(frozen=True)
class CartPoleParams:
    """PyBrain's cart-pole (thesis section 3.4.1) and how it is drawn. SI units.

    Physics: gravity ``g``, pole half-length ``l``, masses, one RK4 step of ``dt``
    per action with force ``max_force * clamp(a, -1, 1)``, the corrected equations of
    motion (theta-dot squared), no friction. Episodes end at ``|theta| > theta_limit``,
    ``|x| > x_limit`` (terminated) or ``n >= max_steps`` (truncated).

    Drawing: ``width x height`` pixels show ``x in [-view_half_width, view_half_width]``
    (the track limits +-2.4 plus half a cart), the ground is the bottom image edge;
    the cart is a ``cart_width x cart_height`` box on the ground and the pole a
    ``pole_width`` thick bar of length ``2 l`` from the middle of the cart's top.
    With the default 5:1 images the upright pole just reaches the top edge.
    The pole is drawn in ``sub_rows`` strips per pixel row; by default enough that a
    strip is at most a quarter of the pole's width (at least 4).
    """

    width: int = 50
    height: int = 10
    max_steps: int = 1000
    gravity: float = 9.81
    pole_half_length: float = 0.5
    pole_mass: float = 0.1
    cart_mass: float = 1.0
    dt: float = 0.02
    max_force: float = 50.0
    theta_limit: float = 0.7
    x_limit: float = 2.4
    init_theta: float = 0.2
    init_x: float = 0.5
    centre_theta: float = 0.05
    centre_x: float = 0.05
    view_half_width: float = 2.75
    cart_width: float = 0.5
    cart_height: float = 0.1
    pole_width: float = 0.1
    sub_rows: int | None = None  # strips per pixel row for the pole; None: automatic

    def __post_init__(self) -> None:
        own = "CartPoleParams"
        check_int(own, "width", self.width, 3)
        check_int(own, "height", self.height, 3)
        check_int(own, "max_steps", self.max_steps, 1)
        if self.sub_rows is not None:
            check_int(own, "sub_rows", self.sub_rows, 1)
        positive = (
            "pole_half_length",
            "pole_mass",
            "cart_mass",
            "dt",
            "view_half_width",
            "cart_width",
            "cart_height",
            "pole_width",
            "theta_limit",
            "x_limit",
        )
        for name in positive:
            check_number(own, name, getattr(self, name), positive=True)
        for name in ("gravity", "max_force", "init_theta", "init_x", "centre_theta", "centre_x"):
            check_number(own, name, getattr(self, name))

    @property
    def strips(self) -> int:
        """Strips per pixel row the pole is drawn with."""
        if self.sub_rows is not None:
            return self.sub_rows
        width_px = self.pole_width * self.width / (2 * self.view_half_width)
        return max(4, math.ceil(4.0 / width_px))
