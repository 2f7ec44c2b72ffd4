"""Full-size reproductions (slow: run with `python -m pytest -m slow`)."""

import pytest

import torch_sfa
from torch_sfa.envs import Pong, collect

from .walks import pong_walk

#: table 4.1 of the thesis: ball_x, ball_y, paddle
THESIS_4_1 = {
    5: (0.8664, 0.8884, 0.9072),
    10: (0.8823, 0.9154, 0.9241),
    20: (0.8878, 0.9347, 0.9309),
    50: (0.8933, 0.9340, 0.9329),
}


@pytest.mark.slow
@pytest.mark.parametrize("size", sorted(THESIS_4_1))
def test_table_4_1_defaults_reach_the_thesis(size):
    """The default SFA-phase data (64 x 1500 frames, the aimed Pong walk) and stack reach the
    thesis's correlations on held-out data at every size (docs/results.md, section 1)."""
    train = collect(Pong(64, image_size=size, seed=0), 1500, pong_walk(seed=0))
    stack = torch_sfa.fit(
        torch_sfa.stacks.sfa_stack(seed=0), train.frames, episode_starts=train.episode_starts
    )
    test = collect(Pong(64, image_size=size, seed=1000), 500, pong_walk(seed=1000))
    _, corr = torch_sfa.best_correlations(stack(test.frames), test.driving_force)
    ball_x, ball_y, _, _, paddle = corr.abs().tolist()
    want_x, want_y, want_paddle = THESIS_4_1[size]
    assert ball_x >= want_x and ball_y >= want_y and paddle >= want_paddle, corr.tolist()
