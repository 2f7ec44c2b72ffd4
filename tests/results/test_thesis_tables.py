"""Full-size reproductions (slow: run with `python -m pytest -m slow`)."""

import pytest

from torch_sfa.experiment import thesis_reference as ref

from .pipeline import experiment, fitted_stack, policy_features, walk_data

TABLE_4_1 = ref.CORRELATION[("pong", False)]


@pytest.mark.slow
@pytest.mark.parametrize("size", ref.sizes("pong"))
def test_table_4_1_defaults_reach_the_thesis(size):
    """train.py's default SFA phase (64 x 1500 frames of the aimed Pong walk, the thesis stack,
    32000 fresh frames) reaches the thesis's correlations for ball x, ball y and the paddle
    at every size (docs/results.md, section 1)."""
    exp = experiment("task=pong", f"task.image_size={size}")
    train, fresh = walk_data(exp, "collect"), walk_data(exp, "analysis")
    _, analysis = policy_features(exp, fitted_stack(exp, train), train, fresh)
    got = {name: abs(c["corr"]) for name, c in analysis.correlation.items()}
    for name in ("ball_x", "ball_y", "paddle_y"):
        assert got[name] >= TABLE_4_1[name][size], (name, got)
