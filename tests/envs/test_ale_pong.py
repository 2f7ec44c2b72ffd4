"""ALE Pong (task ale_pong) on the real emulator: the crop, the RAM driving force checked
against the frames, the action mapping, seeds, and the config path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("ale_py", reason='needs the atari extra: pip install -e ".[atari]"')

from torch_sfa.envs import ALE_PONG, AlePong, AlePongParams, RandomWalk, collect, make_env  # noqa: E402
from torch_sfa.envs.ale_pong import PLAYFIELD  # noqa: E402
from torch_sfa.errors import ArgumentError  # noqa: E402

BALL = 236 / 255  # the ball's (and the walls') ALE luminance; the playfield has no walls


def test_frames_are_the_playfield():
    env = AlePong(2, seed=0, frame_skip=1, max_pool=False)  # obs = the last screen
    obs, _ = env.reset()
    assert obs.shape == (2, 160, 160) and env.frame_shape == (160, 160)
    for _ in range(60):  # past the blank screens of the start
        obs, *_ = env.step(torch.zeros(2))
    raw = np.stack(env.envs.call("_get_obs"))  # the 210 x 160 grayscale screen
    top, left, h, w = PLAYFIELD
    assert (raw[:, top - 1] == 236).all() and (raw[:, top + h] == 236).all()  # the walls
    assert np.allclose(obs.numpy(), raw[:, top : top + h, left : left + w] / 255.0, atol=1e-6)
    small = AlePong(2, seed=0, image_size=40)
    assert small.reset()[0].shape == (2, 40, 40)
    env.close(), small.close()


def test_ram_driving_force_matches_the_frames():
    """Where the ball is in play, RAM[49] - 48 and RAM[54] - 13 are within 2 pixels of the
    centre of its bright pixels; RAM[51] moves up on RIGHT and down on LEFT."""
    env = AlePong(1, seed=3, frame_skip=1, max_pool=False, sticky=0.0)
    env.reset()
    names = env.driving_force_names
    assert names == ("ball_x", "ball_y", "paddle_y", "opponent_y", "ball_in_play")
    seen = 0
    for t in range(300):
        obs, *_ = env.step(torch.tensor([(-1.0) ** (t // 20)]))
        force = dict(zip(names, env.driving_force[0].tolist(), strict=True))
        ys, xs = np.nonzero(np.isclose(obs[0].numpy(), BALL, atol=1e-3))
        if force["ball_in_play"] and len(xs):
            seen += 1
            assert abs(xs.mean() - (force["ball_x"] - 48)) <= 2.0
            assert abs(ys.mean() + PLAYFIELD[0] - (force["ball_y"] - 13)) <= 2.5
    assert seen > 100
    up, down = AlePong(1, seed=0, sticky=0.0), AlePong(1, seed=0, sticky=0.0)
    up.reset(), down.reset()
    for _ in range(10):
        up.step(torch.ones(1)), down.step(-torch.ones(1))
    assert up.driving_force[0, 2] < down.driving_force[0, 2]  # RAM y grows downwards
    env.close(), up.close(), down.close()


def test_seeded_walks_repeat_and_episodes_truncate():
    def walk(seed):
        env = make_env("ale_pong", 3, seed=seed, image_size=20, max_steps=30)
        data = collect(env, 70, RandomWalk(rate=1.0, noise=0.0, retarget_prob=0.2, seed=1))
        env.close()
        return data

    a, b = walk(0), walk(0)
    assert torch.equal(a.frames, b.frames) and torch.equal(a.driving_force, b.driving_force)
    assert a.episode_starts[:, [0, 30, 60]].all() and a.episode_starts.sum() == 9
    assert not torch.equal(a.frames, walk(1).frames)
    assert set(a.rewards.unique().tolist()) <= {-1.0, 0.0, 1.0}
    env = make_env("ale_pong", 3, seed=0, image_size=20, max_steps=30, resize_mode="max")
    brightest = collect(env, 70, RandomWalk(rate=1.0, noise=0.0, retarget_prob=0.2, seed=1))
    env.close()  # the same walk; block maxima are at least the bilinear averages' maxima
    assert torch.equal(brightest.driving_force, a.driving_force)
    assert bool((brightest.frames.amax(-1) >= a.frames.amax(-1) - 1e-6).all())


def test_params_are_checked():
    for key, value in [("image_size", 2), ("frame_skip", 0), ("sticky", 1.5), ("max_steps", 0)]:
        with pytest.raises(ArgumentError) as err:
            AlePongParams(**{key: value})
        assert err.value.name == key
    with pytest.raises(ArgumentError, match="vectorization"):
        AlePongParams(vectorization="threads")
    with pytest.raises(ArgumentError, match="resize_mode"):
        AlePongParams(resize_mode="nearest")
    assert ALE_PONG.frame_shape(AlePongParams(image_size=40)) == (40, 40)


def test_aimed_walk_returns_balls_and_needs_ale_pong():
    """Aiming at every approach (no offset) returns balls: far fewer points lost than the
    plain walk on the same seeds; AleAimedWalk refuses an env without ALE Pong's force."""
    from torch_sfa.envs import Pong
    from torch_sfa.envs.ale_aimed_walk import AleAimedWalk

    def lost(aim_prob):
        env = AlePong(4, seed=2, image_size=10)
        plain = RandomWalk(rate=1.0, noise=0.0, retarget_prob=0.2, seed=1)
        walk = AleAimedWalk(plain, aim_prob=aim_prob, aim_spread=0.0, seed=3)
        data = collect(env, 300, walk)
        env.close()
        return float((data.rewards < 0).sum())

    assert lost(1.0) < 0.5 * lost(0.0)
    with pytest.raises(TypeError, match="ALE Pong"):
        AleAimedWalk(RandomWalk())(None, Pong(2, 10))


def test_aimed_walk_goes_where_the_ball_crosses_the_paddle_face():
    """The target is the ball's y at PADDLE_FACE_X at its last step's velocity, reflected at
    WALLS_Y (closed form here), not the ball's y now."""
    from types import SimpleNamespace

    from torch_sfa.envs.ale_aimed_walk import AleAimedWalk
    from torch_sfa.envs.ale_pong import DRIVING_FORCE_NAMES, PADDLE_TO_BALL, WALLS_Y

    env = SimpleNamespace(driving_force_names=DRIVING_FORCE_NAMES, num_envs=1)
    env.device, env.dtype = torch.device("cpu"), torch.float32
    walk = AleAimedWalk(RandomWalk(seed=0), aim_prob=1.0, aim_spread=0.0, seed=1)
    paddle = 130.0
    for x, y in ((96.0, 92.0), (100.0, 100.0)):  # in play, moving (+4, +8) per step
        env.driving_force = torch.tensor([[x, y, paddle, 100.0, 1.0]])
        action = walk(torch.zeros(1, 4), env)
    # (189 - 100) / 4 = 22.25 steps more: y 100 + 178 = 278, past the bottom wall (205) and
    # back: 205 - (278 - 205) = 132; the paddle's RAM y is PADDLE_TO_BALL above the ball's
    lo, hi = WALLS_Y
    assert lo < 132.0 < hi
    target = 132.0 - PADDLE_TO_BALL
    torch.testing.assert_close(action, torch.tensor([(paddle - target) / 10.0]))


def test_aimed_walk_with_a_lead_waits_until_the_paddle_must_move():
    """aim_lead: the ball is 22.25 steps from the face and the paddle 5 RAM pixels (half an
    action) from the target, so with a lead of 0 the walk keeps the random walk's action,
    and with a lead of 30 it aims."""
    from types import SimpleNamespace

    from torch_sfa.envs.ale_aimed_walk import AleAimedWalk
    from torch_sfa.envs.ale_pong import DRIVING_FORCE_NAMES, PADDLE_TO_BALL

    env = SimpleNamespace(driving_force_names=DRIVING_FORCE_NAMES, num_envs=1)
    env.device, env.dtype = torch.device("cpu"), torch.float32
    paddle = 132.0 - PADDLE_TO_BALL + 5.0

    def last_action(lead, walk_seed):
        walk = AleAimedWalk(
            RandomWalk(seed=walk_seed), aim_prob=1.0, aim_spread=0.0, aim_lead=lead, seed=1
        )
        for x, y in ((96.0, 92.0), (100.0, 100.0)):  # as in the crossing test: target 125
            env.driving_force = torch.tensor([[x, y, paddle, 100.0, 1.0]])
            action = walk(torch.zeros(1, 4), env)
        return action

    torch.testing.assert_close(last_action(30.0, 0), torch.tensor([0.5]))
    plain = RandomWalk(seed=0)
    for _ in range(2):
        expected = plain(torch.zeros(1, 4), env)
    torch.testing.assert_close(last_action(0.0, 0), expected)
