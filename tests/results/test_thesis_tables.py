"""Full-size reproductions (slow: run with `python -m pytest -m slow`)."""

import pytest

import torch_sfa
from torch_sfa.envs import Pong, RandomWalk, collect

PONG_WALK = {"rate": 1.0, "noise": 0.0, "retarget_prob": 0.2}  # conf/task/pong.yaml

#: table 4.1 of the thesis: ball_x, ball_y, paddle at the sizes our defaults reach
THESIS_4_1 = {10: (0.8823, 0.9154, 0.9241), 20: (0.8878, 0.9347, 0.9309)}


@pytest.mark.slow
@pytest.mark.parametrize("size", sorted(THESIS_4_1))
def test_table_4_1_defaults_reach_the_thesis(size):
    """The default SFA-phase data (64 x 1500 frames, the Pong walk) and stack reach the
    thesis's correlations on held-out data (docs/results.md, section 1)."""
    train = collect(Pong(64, image_size=size, seed=0), 1500, RandomWalk(**PONG_WALK, seed=1))
    stack = torch_sfa.fit(
        torch_sfa.stacks.sfa_stack(seed=0), train.frames, episode_starts=train.episode_starts
    )
    test = collect(Pong(64, image_size=size, seed=1000), 500, RandomWalk(**PONG_WALK, seed=1001))
    _, corr = torch_sfa.best_correlations(stack(test.frames), test.driving_force)
    ball_x, ball_y, _, _, paddle = corr.abs().tolist()
    want_x, want_y, want_paddle = THESIS_4_1[size]
    assert ball_x >= want_x and ball_y >= want_y and paddle >= want_paddle, corr.tolist()
