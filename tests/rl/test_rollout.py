import pytest
import torch
from rl_tiny_env import TinyEnv

from torch_sfa.rl import LinearPolicy, rollout

R, P = 2, 3
LENGTHS = torch.tensor([3, 7, 1, 12, 5, 4])
STARTS = torch.tensor([0.1, -0.5, 0.3, 0.9, -0.2, 0.0])


def _features():
    torch.manual_seed(0)
    return torch.nn.Linear(6, 2)


def test_returns_equal_one_by_one_sum():
    feats = _features()
    params = torch.randn(R, P, 3, generator=torch.Generator().manual_seed(1))
    env = TinyEnv(LENGTHS, STARTS)
    res = rollout(env, feats, params, max_steps=10, seed=3)
    assert env.last_seed == 3
    assert res.returns.shape == (R, P) and res.lengths.shape == (R, P)
    assert res.lengths.flatten().tolist() == LENGTHS.clamp(max=10).tolist()
    assert res.steps == 10
    flat = params.reshape(R * P, 3)
    pol = LinearPolicy(2)
    for i in range(R * P):  # the same episodes, one env at a time
        one = TinyEnv(LENGTHS[i : i + 1], STARTS[i : i + 1])
        obs, _ = one.reset()
        total = 0.0
        for _ in range(10):
            with torch.no_grad():
                f = feats(obs.reshape(1, -1))
            a = pol(flat[i : i + 1], f)
            obs, r, term, trunc, _ = one.step(a)
            total += float(r)
            if bool(term | trunc):
                break
        assert float(res.returns.flatten()[i]) == pytest.approx(total, rel=1e-6, abs=1e-6)


def test_finished_episodes_are_frozen():
    feats = _features()
    params = torch.randn(R, P, 3)
    env = TinyEnv(LENGTHS, STARTS)
    short = rollout(env, feats, params, max_steps=100)
    assert short.steps == int(LENGTHS.max())  # stops as soon as all are done
    assert env.stepped.tolist() == LENGTHS.tolist()  # never stepped after the end
    again = rollout(TinyEnv(LENGTHS, STARTS), feats, params, max_steps=200)
    torch.testing.assert_close(short.returns, again.returns)


def test_driving_force_source_and_identity_features():
    params = torch.randn(R, P, 2)  # 2 driving-force components, no bias
    res = rollout(TinyEnv(LENGTHS, STARTS), None, params, 20, source="driving_force")
    assert torch.isfinite(res.returns).all()


def test_bad_shapes():
    feats = _features()
    env = TinyEnv(LENGTHS, STARTS)
    with pytest.raises(ValueError, match=r"rollout: env.num_envs must equal R \* P = 2 \* 2 = 4"):
        rollout(env, feats, torch.zeros(2, 2, 3), 5)
    with pytest.raises(ValueError, match=r"rollout: params must have shape \(R, P, n\)"):
        rollout(env, feats, torch.zeros(6, 3), 5)
    with pytest.raises(ValueError, match="needs 3 \\(with bias\\) or 2"):
        rollout(env, feats, torch.zeros(R, P, 5), 5)
    with pytest.raises(ValueError, match="rollout: features must map"):
        rollout(env, lambda x: x[:2], torch.zeros(R, P, 3), 5)
    with pytest.raises(ValueError, match="rollout: source"):
        rollout(env, feats, torch.zeros(R, P, 3), 5, source="pixels")


def test_non_finite_features_are_refused_naming_the_step_and_env():
    steps = []

    def features(x):  # env 4's features overflow at step 2
        f = x[:, :2].clone()
        if len(steps) == 2:
            f[4, 1] = float("inf")
        steps.append(1)
        return f

    env = TinyEnv(torch.full((R * P,), 9), STARTS)
    with pytest.raises(ValueError, match=r"not finite \(NaN or inf\) at step 2 of env 4"):
        rollout(env, features, torch.zeros(R, P, 3), 5)
    assert env.stepped.tolist() == [2] * (R * P)  # refused before the policy acts on it


def test_real_pong():
    envs = pytest.importorskip("torch_sfa.envs")
    try:
        env = envs.Pong(R * P, max_steps=40, seed=0)
    except Exception as err:  # the env is being written concurrently
        pytest.skip(f"Pong not usable: {err}")
    params = torch.randn(R, P, 6, generator=torch.Generator().manual_seed(0))
    res = rollout(env, None, params, 60, source="driving_force", seed=1)
    assert torch.isfinite(res.returns).all() and (res.lengths <= 40).all()
    res2 = rollout(envs.Pong(R * P, max_steps=40), None, params, 60, source="driving_force", seed=1)
    torch.testing.assert_close(res.returns, res2.returns)
    frames = rollout(env, torch.nn.Flatten(), torch.zeros(R, P, 101), 5, seed=2)
    assert frames.returns.shape == (R, P)


def test_start_groups_give_a_group_one_start():
    """One policy for all: the episodes of a start group play alike (cart-pole's dynamics
    are deterministic given the start), other groups and a plain reset differ."""
    from torch_sfa.envs import CartPole

    params = torch.tensor([1.0, 0.4, 0.2, 0.3, 0.0]).expand(R, P, 5)  # a pole-holding policy
    groups = torch.tensor([0, 0, 0, 1, 1, 1])  # each search's samples share a start
    env = CartPole(R * P, max_steps=200, seed=0)
    shared = rollout(env, None, params, 200, source="driving_force", seed=4, start_groups=groups)
    assert (shared.returns == shared.returns[:, :1]).all()
    assert shared.returns[0, 0] != shared.returns[1, 0]
    plain = rollout(env, None, params, 200, source="driving_force", seed=4)
    assert not (plain.returns == plain.returns[:, :1]).all()
