"""GymnasiumEnv on real Gymnasium envs: a small image env defined here (a gymnasium.Env, run
through Gymnasium's own vector envs and wrappers) and, in test_ale_pong.py, ALE Pong.

References: the luma formula and Pillow's antialiased bilinear resize for the frames; the
env's own state for the driving force, the final observations and the masks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

gym = pytest.importorskip("gymnasium", reason='needs the atari extra: pip install -e ".[atari]"')

from PIL import Image  # noqa: E402

from torch_sfa.envs import BoxActions, DiscreteActions, GymnasiumEnv, RandomWalk, collect  # noqa: E402
from torch_sfa.errors import ArgumentError  # noqa: E402
from torch_sfa.rl import rollout  # noqa: E402

H, W = 24, 20


class Blob(gym.Env):
    """A bright 4x4 square on a coloured background that moves with the action; RGB uint8
    frames. Discrete(3): 0 up, 1 stay, 2 down (or a Box(1,) speed with ``box=True``).
    Reward: the row; the episode ends after ``length`` steps (terminated)."""

    metadata = {"render_modes": []}

    def __init__(self, length: int = 7, box: bool = False) -> None:
        self.observation_space = gym.spaces.Box(0, 255, (H, W, 3), np.uint8)
        if box:
            self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
        else:
            self.action_space = gym.spaces.Discrete(3)
        self.length, self.box = length, box
        self.row = self.col = self.t = 0

    def _obs(self) -> np.ndarray:
        img = np.empty((H, W, 3), np.uint8)
        img[...] = (30, 60, 90)
        img[self.row : self.row + 4, self.col : self.col + 4] = (250, 200, 100)
        return img

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.row = int(self.np_random.integers(0, H - 4))
        self.col = int(self.np_random.integers(0, W - 4))
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        move = float(np.asarray(action).reshape(-1)[0]) if self.box else int(action) - 1
        self.row = int(np.clip(round(self.row + move), 0, H - 4))
        self.t += 1
        return self._obs(), float(self.row), self.t >= self.length, False, {}


def position(env) -> list[float]:
    return [float(env.row), float(env.col)]


def make(n=3, **kw) -> GymnasiumEnv:
    kw.setdefault("driving_force", position)
    kw.setdefault("driving_force_names", ("row", "col"))
    return GymnasiumEnv(Blob, n, seed=kw.pop("seed", 0), **kw)


def luma(img: np.ndarray) -> np.ndarray:
    return (img.astype(np.float64) / 255.0) @ np.array([0.299, 0.587, 0.114])


def test_frames_grayscale_crop_resize_against_references():
    env = make(grayscale=True)
    obs, info = env.reset()
    raw = np.stack(env.envs.call("_obs"))
    assert obs.shape == (3, H, W) and obs.dtype == torch.float32
    assert np.allclose(obs.numpy(), luma(raw), atol=1e-6)
    assert info["episode_starts"].all()
    env.close()

    env = make(crop=(2, 3, 16, 12), resize=(8, 6))
    obs, _ = env.reset()
    raw = np.stack(env.envs.call("_obs"))
    assert env.frame_shape == (8, 6) and obs.shape == (3, 8, 6)
    for i in range(3):
        cropped = luma(raw[i])[2:18, 3:15].astype(np.float32)
        ref = np.asarray(Image.fromarray(cropped, mode="F").resize((6, 8), Image.BILINEAR))
        assert np.abs(obs[i].numpy() - ref).max() < 1e-4  # torch's antialias follows Pillow
    assert 0.0 <= float(obs.min()) and float(obs.max()) <= 1.0
    env.close()

    for mode, reduce in (("area", np.mean), ("max", np.max)):  # 4x4 blocks: means, maxima
        env = make(crop=(0, 0, 24, 20), resize=(6, 5), resize_mode=mode)
        obs, _ = env.reset()
        raw = np.stack(env.envs.call("_obs"))
        blocks = reduce(luma(raw).reshape(3, 6, 4, 5, 4), axis=(2, 4))
        assert np.allclose(obs.numpy(), blocks, atol=1e-6)
        env.close()
    with pytest.raises(ArgumentError, match="resize_mode"):
        make(resize=(6, 5), resize_mode="nearest")


def test_colour_frames_and_half_precision():
    env = make(grayscale=False, dtype=torch.float16)
    obs, _ = env.reset()
    assert obs.shape == (3, H, W, 3) and obs.dtype == torch.float16
    raw = np.stack(env.envs.call("_obs"))
    assert np.allclose(obs.float().numpy(), raw / 255.0, atol=1e-3)
    with pytest.raises(ArgumentError, match="time_frame"):
        make(grayscale=False, time_frame=True)


def test_driving_force_final_obs_and_autoreset():
    env = make(n=2)
    obs, _ = env.reset()
    states = [position(e.unwrapped) for e in env.envs.envs]
    assert torch.equal(env.driving_force, torch.tensor(states))
    before = None
    for t in range(7):
        before = obs.clone()
        force_before = env.driving_force.clone()
        obs, reward, terminated, truncated, info = env.step(torch.full((2,), 1.0))  # down
        rows = torch.tensor([e.unwrapped.row for e in env.envs.envs], dtype=torch.float32)
        assert torch.equal(env.driving_force[:, 0], rows)
        if t < 6:
            assert not terminated.any() and not info["episode_starts"].any()
            assert "final_obs" not in info
            assert torch.equal(reward, rows)  # the reward of this step: the row reached
    # the 7th step ended both episodes: obs is the new episode's, final_obs the last one
    assert terminated.all() and info["episode_starts"].all() and info["_final_obs"].all()
    raw = np.stack(env.envs.call("_obs"))
    assert np.allclose(obs.numpy(), luma(raw), atol=1e-6)
    last_rows = (force_before[:, 0] + 1).clamp(max=H - 4)
    assert torch.equal(info["final_driving_force"][:, 0], last_rows)
    assert not torch.equal(info["final_obs"], obs)
    assert before is not None and info["final_obs"].shape == obs.shape
    env.close()


def test_discrete_and_box_action_maps():
    bins = DiscreteActions((3, 0, 2))
    a = torch.tensor([-1.0, -0.5, -0.34, -0.33, 0.0, 0.33, 0.34, 1.0])
    assert bins(a).tolist() == [3, 3, 3, 0, 0, 0, 2, 2]
    box = BoxActions(-2.0, 2.0)
    assert np.allclose(box(torch.tensor([-1.0, 0.0, 0.5, 3.0]))[:, 0], [-2.0, 0.0, 1.0, 2.0])
    env = make(n=2, env_kwargs={"box": True})
    env.reset()
    rows = [e.unwrapped.row for e in env.envs.envs]
    env.step(torch.tensor([1.0, -1.0]))  # +2 and -2 rows
    assert [e.unwrapped.row for e in env.envs.envs] == [
        min(rows[0] + 2, H - 4),
        max(rows[1] - 2, 0),
    ]
    with pytest.raises(ArgumentError, match="actions"):
        make(actions=DiscreteActions((0, 5)))  # Blob has 3 actions
    with pytest.raises(ArgumentError, match="must be action indices"):
        DiscreteActions(())


def test_active_mask_holds_the_inactive_envs():
    env = make(n=3)
    obs, _ = env.reset()
    force = env.driving_force.clone()
    active = torch.tensor([True, False, True])
    obs2, reward, terminated, truncated, _ = env.step(torch.ones(3), active=active)
    assert torch.equal(obs2[1], obs[1]) and torch.equal(env.driving_force[1], force[1])
    assert reward[1] == 0 and not terminated[1] and not truncated[1]
    assert not torch.equal(obs2[0], obs[0]) or force[0, 0] == H - 4


def test_time_frame_pairs_current_and_previous():
    env = make(n=2, time_frame=True)
    obs, _ = env.reset()
    assert obs.shape == (2, 2, H, W) and torch.equal(obs[:, 0], obs[:, 1])
    obs2, *_ = env.step(torch.ones(2))
    assert torch.equal(obs2[:, 1], obs[:, 0])
    for _ in range(6):
        obs2, _, terminated, _, info = env.step(torch.ones(2))
    assert terminated.all() and torch.equal(obs2[:, 0], obs2[:, 1])  # a first frame, paired


def test_seeds_repeat_and_collect_rollout_work_unchanged():
    def walk_data(seed):
        env = make(n=4, seed=seed)
        data = collect(env, 20, RandomWalk(seed=1), seed=seed)
        env.close()
        return data

    a, b, c = walk_data(5), walk_data(5), walk_data(6)
    assert torch.equal(a.frames, b.frames) and torch.equal(a.driving_force, b.driving_force)
    assert not torch.equal(a.frames, c.frames)
    assert a.frames.shape == (4, 20, H * W) and a.driving_force.shape == (4, 20, 2)
    assert a.episode_starts[:, 0].all() and a.episode_starts[:, 7].all()  # 7-step episodes
    env = make(n=6)
    result = rollout(env, None, torch.zeros(2, 3, 2), max_steps=50, source="driving_force")
    assert result.lengths.eq(7).all() and result.steps == 7  # each episode once, then held


def test_errors_name_the_argument():
    with pytest.raises(ArgumentError, match="observation_space"):
        GymnasiumEnv("CartPole-v1", 2)  # state vectors, not images
    with pytest.raises(ArgumentError, match="crop"):
        make(crop=(20, 0, 10, 10))
    with pytest.raises(ArgumentError, match="driving_force_names"):
        GymnasiumEnv(Blob, 2, driving_force_names=("row",))
    with pytest.raises(ArgumentError, match="driving_force"):
        env = make(driving_force=position, driving_force_names=("row",))  # gives 2 values
        env.reset()
    with pytest.raises(ArgumentError, match="vectorization"):
        make(vectorization="threads")
    env = make()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(torch.zeros(3))
    env.reset()
    with pytest.raises(ArgumentError, match="action"):
        env.step(torch.zeros(2))


def test_async_workers_give_the_sync_results():
    sync, workers = make(n=2, seed=4), make(n=2, seed=4, vectorization="async")
    try:
        for env in (sync, workers):
            env.reset()
        for _ in range(9):  # across an autoreset
            a = sync.step(torch.tensor([1.0, -1.0]))
            b = workers.step(torch.tensor([1.0, -1.0]))
            assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
            assert torch.equal(sync.driving_force, workers.driving_force)
    finally:
        sync.close(), workers.close()


def test_start_groups_seed_the_envs_of_a_group_alike():
    """Env i is seeded with seed + group i: a group's envs start as one, and as the env a
    plain reset seeds with that seed (env ``group`` of it); without a seed it is refused."""
    grouped, plain = make(n=4), make(n=4)
    try:
        obs, _ = grouped.reset(seed=10, start_groups=torch.tensor([1, 1, 0, 3]))
        ref, _ = plain.reset(seed=10)
        torch.testing.assert_close(obs, ref[[1, 1, 0, 3]], rtol=0, atol=0)
        assert not torch.equal(ref[0], ref[1])
        with pytest.raises(ArgumentError, match="start_groups"):
            grouped.reset(seed=None, start_groups=torch.zeros(4, dtype=torch.long))
        with pytest.raises(ArgumentError, match="start_groups"):
            grouped.reset(seed=0, start_groups=torch.zeros(3, dtype=torch.long))
    finally:
        grouped.close(), plain.close()
