"""AimedWalk and pong.intercept_y: the aim is exact, rallies fill the court, seeding, errors."""

import pytest
import torch

from torch_sfa.envs import AimedWalk, CartPole, Pong, RandomWalk, collect
from torch_sfa.envs import pong as P


def _random_states(n: int, seed: int) -> P.PongState:
    g = torch.Generator().manual_seed(seed)
    p = P.PongParams()
    u = torch.rand(4, n, generator=g, dtype=torch.float64)
    angle = (2 * u[2] - 1) * torch.deg2rad(torch.tensor(70.0, dtype=torch.float64))
    heading = torch.where(u[3] < 0.5, -1.0, 1.0).to(torch.float64)
    zeros = torch.zeros(n, dtype=torch.int64)
    return P.PongState(
        ball_x=p.x_paddle + 1 + u[0] * (p.x_max - p.x_paddle - 2),
        ball_y=p.y_min + u[1] * (p.y_max - p.y_min),
        dir_x=heading * torch.cos(angle),
        dir_y=torch.sin(angle),
        paddle_y=torch.full((n,), 50.0, dtype=torch.float64),
        bounces=zeros,
        steps=zeros.clone(),
    )


def _fly_to_paddle(state: P.PongState, p: P.PongParams) -> torch.Tensor:
    """Reference: step the ball (paddle held still, far away) until it crosses the paddle
    face; the crossing y by linear interpolation within the last step. Float64."""
    crossed = torch.full_like(state.ball_y, float("nan"))
    s = state
    for _ in range(200):
        nxt, _, _, _ = P.step_state(s, torch.zeros_like(s.ball_x), p)
        vx, vy = s.dir_x * p.ball_speed, s.dir_y * p.ball_speed
        cross = (s.ball_x + vx < p.x_paddle) & crossed.isnan()
        t = (s.ball_x - p.x_paddle) / -vx
        y, _ = P.fold(s.ball_y + t * vy, p.y_min, p.y_max)
        crossed = torch.where(cross, y, crossed)
        s = nxt
    return crossed


def test_intercept_is_where_the_ball_reaches_the_paddle_face():
    p = P.PongParams(paddle_length=1e-3, max_steps=10_000)  # a point paddle misses: no bounce
    state = _random_states(256, seed=0)
    torch.testing.assert_close(P.intercept_y(state, p), _fly_to_paddle(state, p))


def test_a_paddle_at_the_intercept_hits_and_one_beside_it_misses():
    p = P.PongParams()
    state = _random_states(256, seed=1)
    reach = p.paddle_length / 2 + p.ball_radius
    for shift, want_hit in ((0.0, True), (reach + 1.0, False), (-reach - 1.0, False)):
        y = P.intercept_y(state, p) + shift
        inside = (y >= p.paddle_min) & (y <= p.paddle_max)  # a clamped paddle could still hit
        s = P.PongState(**{**vars(state), "paddle_y": y.clamp(p.paddle_min, p.paddle_max)})
        hit = torch.zeros(256, dtype=torch.bool)
        done = torch.zeros(256, dtype=torch.bool)
        for _ in range(60):
            s, reward, terminated, _ = P.step_state(s, torch.zeros(256, dtype=s.ball_x.dtype), p)
            hit |= (reward > 0) & ~done
            done |= (reward > 0) | terminated
        assert done.all()
        assert torch.equal(hit[inside], torch.full_like(hit[inside], want_hit))


def test_always_aiming_returns_every_ball():
    """Pong easy: the paddle reaches every intercept in time, so no ball is missed and every
    episode ends on its 10th bounce (reward 1), none on a miss (reward 0)."""
    env = Pong(32, 5, seed=0)
    walk = AimedWalk(RandomWalk(seed=1), aim_prob=1.0, aim_spread=10.0, seed=2)
    data = collect(env, 400, walk, seed=0)
    last_steps = data.rewards[:, :-1][data.episode_starts[:, 1:]]
    assert last_steps.numel() >= 32
    assert torch.all(last_steps == 1)


def test_aiming_at_a_fifth_of_the_balls_fills_the_right_half():
    plain = collect(Pong(64, 10, seed=0), 600, RandomWalk(rate=1.0, noise=0.0, seed=1), seed=0)
    aimed = collect(
        Pong(64, 10, seed=0),
        600,
        AimedWalk(RandomWalk(rate=1.0, noise=0.0, seed=1), aim_prob=0.2, seed=2),
        seed=0,
    )

    def stats(d):
        episodes = d.episode_starts.sum()
        x, y, paddle = (d.driving_force[..., i].flatten() for i in (0, 1, 4))
        r = torch.corrcoef(torch.stack((y, paddle)))[0, 1]
        return float(d.rewards.sum() / episodes), float((x > 50).float().mean()), float(r)

    hits_plain, right_plain, _ = stats(plain)
    hits_aimed, right_aimed, r_aimed = stats(aimed)
    assert hits_aimed > 1.8 * hits_plain
    assert right_aimed > right_plain + 0.05
    assert abs(r_aimed) < 0.4  # the paddle still mostly wanders: not a copy of ball y


def test_no_aim_is_the_plain_walk_and_a_seed_repeats():
    def actions(walk):
        return collect(Pong(8, 5, seed=3), 200, walk, seed=3).actions

    plain = actions(RandomWalk(seed=4))
    torch.testing.assert_close(actions(AimedWalk(RandomWalk(seed=4), aim_prob=0.0)), plain)
    aimed = actions(AimedWalk(RandomWalk(seed=4), aim_prob=0.5, seed=5))
    torch.testing.assert_close(actions(AimedWalk(RandomWalk(seed=4), aim_prob=0.5, seed=5)), aimed)
    assert not torch.equal(aimed, plain)


@pytest.mark.parametrize("kwargs", [{"aim_prob": 1.5}, {"aim_prob": -0.1}, {"aim_spread": -1.0}])
def test_bad_settings_are_rejected(kwargs):
    with pytest.raises(ValueError, match="AimedWalk"):
        AimedWalk(RandomWalk(), **kwargs)


def test_aiming_needs_pong():
    with pytest.raises(TypeError, match="AimedWalk.*CartPole"):
        collect(CartPole(2, seed=0), 3, AimedWalk(RandomWalk(seed=0)), seed=0)
