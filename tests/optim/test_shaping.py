import pytest
import torch

from torch_sfa.optim import rank_utilities, top_linear, window_utility


def test_top_linear_matches_pybrain_rule():
    # n = 10, top 0.5: worst 5 get 0, top 5 linear 0 .. 1 (PyBrain's TopLinearRanking)
    u = top_linear(torch.arange(10), 10, 0.5)
    expected = torch.tensor([0, 0, 0, 0, 0, 0, 0.25, 0.5, 0.75, 1.0])
    torch.testing.assert_close(u.float(), expected)
    assert top_linear(torch.arange(4), 4, 1.0).tolist() == pytest.approx([0, 1 / 3, 2 / 3, 1])
    # top m = 1: only the best counts
    assert top_linear(torch.arange(5), 5, 0.1).tolist() == [0, 0, 0, 0, 1]


def test_hand_made_window_ranks():
    f = torch.tensor([3.0, -1.0, 7.0, 0.0, 5.0, 2.0])  # ranks 3 0 5 1 4 2
    u = rank_utilities(f, top_fraction=0.5)  # cut at 3: ranks 3, 4, 5 -> 0, .5, 1
    torch.testing.assert_close(u, torch.tensor([0.0, 0, 1, 0, 0.5, 0]))
    valid = torch.tensor([True] * 6 + [False] * 2)
    window = torch.cat([f, torch.tensor([99.0, 99.0])])  # invalid slots are ignored
    assert float(window_utility(torch.tensor(5.0), window, valid, 0.5)) == pytest.approx(0.5)


def test_ties_get_average_utility():
    f = torch.tensor([1.0, 2.0, 2.0, 3.0])  # top 1.0: u(rank) = 0, 1/3, 2/3, 1
    u = rank_utilities(f, top_fraction=1.0)
    torch.testing.assert_close(u, torch.tensor([0.0, 0.5, 0.5, 1.0]))
    const = rank_utilities(torch.zeros(50), top_fraction=0.5)
    assert torch.isfinite(const).all() and (const > 0.2).all()
    torch.testing.assert_close(
        const, torch.full((50,), float(top_linear(torch.arange(50), 50, 0.5).mean()))
    )


def test_bad_top_fraction():
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="rank_utilities: top_fraction"):
            rank_utilities(torch.zeros(3), bad)
