"""AimedWalk and pong.intercept_y: the aim is exact, rallies fill the court, seeding, errors."""

import pytest
import torch

from torch_sfa.envs import AimedWalk, CartPole, Pong, RandomWalk, collect
from torch_sfa.envs import pong as P
from torch_sfa.envs.balancing_walk import BalancingWalk
from torch_sfa.errors import ArgumentError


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


def test_just_in_time_aims_from_the_last_step_that_still_reaches_the_target():
    from torch_sfa.envs.aimed_walk import just_in_time

    steps = torch.tensor([10.0, 10.0, 10.0, 3.0])
    gap = torch.tensor([50.0, -50.0, 20.0, 0.0])  # speed 5: 10, 10, 4 and 0 steps of travel
    assert just_in_time(steps, gap, 5.0, 0.0).tolist() == [True, True, False, False]
    assert just_in_time(steps, gap, 5.0, 3.0).tolist() == [True, True, False, True]


def test_aiming_just_in_time_returns_every_ball_and_wanders_before():
    """With aim_lead the walk still returns every ball on Pong easy, but follows the random
    walk until the last steps of an approach, so its paddle is less tied to the ball's y
    than when aiming for the whole approach."""

    def walk_data(lead):
        walk = AimedWalk(RandomWalk(seed=1), aim_prob=1.0, aim_spread=10.0, aim_lead=lead, seed=2)
        return collect(Pong(32, 5, seed=0), 400, walk, seed=0)

    late, whole = walk_data(2.0), walk_data(None)
    last_steps = late.rewards[:, :-1][late.episode_starts[:, 1:]]
    assert last_steps.numel() >= 32 and torch.all(last_steps == 1)  # every episode: 10 hits
    plain = collect(Pong(32, 5, seed=0), 400, RandomWalk(seed=1), seed=0)
    same = (late.actions == plain.actions).float().mean()
    assert float(same) > (whole.actions == plain.actions).float().mean() + 0.1

    def r_paddle_ball_y(d):
        y, paddle = (d.driving_force[..., i].flatten() for i in (1, 4))
        return float(torch.corrcoef(torch.stack((y, paddle)))[0, 1])

    assert abs(r_paddle_ball_y(late)) < abs(r_paddle_ball_y(whole))


def test_no_lead_is_the_whole_approach_bitwise():
    def actions(walk):
        return collect(Pong(8, 5, seed=3), 200, walk, seed=3).actions

    whole = actions(AimedWalk(RandomWalk(seed=4), aim_prob=0.5, seed=5))
    assert torch.equal(
        actions(AimedWalk(RandomWalk(seed=4), aim_prob=0.5, aim_lead=None, seed=5)), whole
    )
    late = actions(AimedWalk(RandomWalk(seed=4), aim_prob=0.5, aim_lead=1.0, seed=5))
    assert not torch.equal(late, whole)


@pytest.mark.parametrize("lead", [-1.0, float("inf"), "2", True])
def test_bad_leads_are_refused_naming_the_argument(lead):
    with pytest.raises(ArgumentError, match="AimedWalk: aim_lead"):
        AimedWalk(RandomWalk(), aim_lead=lead)
    with pytest.raises(ArgumentError, match="BalancingWalk: aim_lead"):
        BalancingWalk(RandomWalk(), aim_lead=2.0)
