"""Small versions of the thesis experiments (docs/results.md): each checks the direction of a
published result on a short run of train.py's phases, so a change that breaks a result fails
the suite. The thesis's numbers come from ``torch_sfa.experiment.thesis_reference``."""

import pytest
import torch

import torch_sfa
from torch_sfa.experiment import thesis_reference as ref
from torch_sfa.experiment.rl_phase import RlPhase
from torch_sfa.experiment.sfa_phase import fit_policy_features

from .pipeline import experiment, fitted_stack, policy_features, walk_data

#: short SFA-phase data: 16 envs x 600 training steps, x 500 fresh steps
SHORT = ("collect.envs=16", "collect.frames=9600", "analysis.frames=8000")


def _phase(*overrides: str):
    """Experiment, training data, fresh data, fitted stack and analysis of a short run."""
    exp = experiment(*SHORT, *overrides)
    train, fresh = walk_data(exp, "collect"), walk_data(exp, "analysis")
    stack = fitted_stack(exp, train)
    return exp, train, fresh, stack, policy_features(exp, stack, train, fresh)[1]


@pytest.fixture(scope="module")
def pong10():
    """The thesis stack fitted on a short 10x10 random walk (the aimed walk of task=pong)."""
    return _phase("task=pong", "task.image_size=10")


def _corr(analysis, name: str) -> float:
    return abs(analysis.correlation[name]["corr"])


def test_table_4_1_sfa_finds_ball_y_and_paddle_at_10x10(pong10):
    *_, a = pong10
    assert _corr(a, "ball_y") > 0.8 and _corr(a, "paddle_y") > 0.8 and _corr(a, "ball_x") > 0.7
    # the direction is not in a single frame (the thesis: "do not make sense")
    assert _corr(a, "dir_y") < 0.5
    assert ref.CORRELATION[("pong", False)]["dir_y"][10] < 0.5


def test_table_4_1_returning_balls_lifts_ball_x():
    """The aimed walk (rallies in the data) gives a more linear ball-x feature than the plain
    walk, which misses most balls (docs/results.md, section 1). At 5x5, where the gap is
    largest, on 32000 training frames: +0.04-0.06 on seeds 0-2 (on 9600 frames it is noise)."""
    walks = {}
    for aim in (0.2, 0.0):
        *_, a = _phase(
            "task=pong", "task.image_size=5", "collect.frames=32000", f"task.walk.aim_prob={aim}"
        )
        walks[aim] = _corr(a, "ball_x")
    assert walks[0.2] > walks[0.0] + 0.02, walks


def test_sfa_beats_pca_on_the_ball(pong10):
    """On 8 features each: the first 8 SFA outputs and the first 8 principal components."""
    _, train, fresh, stack, _ = pong10
    pca = experiment(*SHORT, "task=pong", "task.image_size=10", "features=pca")
    pca_stack = fitted_stack(pca, train)
    names = pca.task.driving_force_names
    first8 = {"k": 8, "select_by": "first", "names": names}
    sfa8, _ = fit_policy_features(stack, train, fresh, **first8)
    pca8, _ = fit_policy_features(pca_stack, train, fresh, **first8)
    with torch.no_grad():
        _, c_sfa = torch_sfa.best_correlations(sfa8(fresh.inputs), fresh.driving_force)
        _, c_pca = torch_sfa.best_correlations(pca8(fresh.inputs), fresh.driving_force)
    ball_y = names.index("ball_y")
    assert float(c_sfa.abs()[ball_y]) > float(c_pca.abs()[ball_y]) + 0.05


def test_figure_4_1_a_few_features_are_slower_than_every_pixel(pong10):
    *_, a = pong10
    slower = int((a.eta_features < a.eta_input_min).sum())
    assert 1 <= slower <= 16, (slower, ref.SLOWER_THAN_INPUTS[10])  # thesis: 8-9 at 10x10


def test_figure_4_8_walls_are_constant_only_in_large_images():
    for size, constant in ((5, False), (20, True)):
        exp = experiment("task=pong", f"task.image_size={size}", "collect.envs=4")
        data = walk_data(exp, frames=800)
        var = data.frames.reshape(-1, size * size).var(0)
        assert bool((var == 0).any()) is constant


def test_section_4_2_cartpole_driving_force_is_faster_than_the_slowest_features():
    *_, a = _phase("task=cartpole", "task.width=30", "task.height=6", "features.stack.layers=2")
    assert float(a.eta_features[0]) < min(a.eta_driving_force.values())


def _fem_on_driving_force(*overrides: str) -> list[float]:
    """The RL phase of ``features=driving_force`` (the config's FEM, std 0.5, inflation 1.2;
    8 runs x popsize 10), standardized on a short walk. Returns the mean return per
    generation."""
    exp = experiment(
        "features=driving_force",
        "collect.envs=8",
        "collect.frames=2400",
        "analysis.frames=800",
        "rl.runs=8",
        "rl.popsize=10",
        *overrides,
    )
    train, fresh = walk_data(exp, "collect"), walk_data(exp, "analysis")
    features, _ = policy_features(exp, fitted_stack(exp, train), train, fresh)
    env = exp.task.make_env(exp.rl.runs * exp.rl.popsize, exp.device, exp.seed)
    source = exp.features.source
    phase = RlPhase(features, env, exp.optimizer, exp.rl, seed=exp.seed, source=source)
    return [float(phase.step().mean()) for _ in range(exp.rl.generations)]


def test_figure_4_9_fem_learns_pong_on_the_driving_force():
    """RL on the (standardized) driving force: the mean reward rises within 300 episodes."""
    curve = _fem_on_driving_force("task=pong", "task.image_size=5", "rl.episodes=300")
    first, last = sum(curve[:5]) / 5, sum(curve[-5:]) / 5
    assert last > first + 1.0, curve


def test_figure_4_15_fem_learns_cartpole_on_the_driving_force():
    """Cart-pole RL on the standardized driving force: the return rises within 200 episodes
    (docs/results.md, section 5; episodes capped at 200 steps to keep the test short)."""
    curve = _fem_on_driving_force(
        "task=cartpole", "task.width=30", "task.height=6", "rl.max_steps=200", "rl.episodes=200"
    )
    first, last = sum(curve[:3]) / 3, sum(curve[-3:]) / 3
    assert last > first + 50.0, curve
