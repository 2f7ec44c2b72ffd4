"""``torch_sfa.analysis.moving_average``, the one smoothing of reward curves, against
hand-computed values and the closed form of a ramp."""

import pytest
import torch

from torch_sfa.analysis import moving_average


def test_short_series_by_hand():
    y = torch.tensor([1.0, 2.0, 3.0, 4.0, 5.0])
    # trailing window of 3: the first two points average what exists so far
    assert moving_average(y, 3).tolist() == [1.0, 1.5, 2.0, 3.0, 4.0]
    assert moving_average(y, 1).tolist() == y.tolist()
    # a window longer than the series is the running mean
    assert moving_average(y, 10).tolist() == [1.0, 1.5, 2.0, 2.5, 3.0]


def test_ramp_closed_form():
    """For y_i = a i + b the trailing mean over w points is y_i - a (w - 1) / 2 once i >= w - 1,
    and the mean of y_0..y_i = a i / 2 + b before."""
    a, b, w, n = 0.5, -2.0, 7, 40
    i = torch.arange(n, dtype=torch.float64)
    got = moving_average(a * i + b, w)
    want = torch.where(i >= w - 1, a * i + b - a * (w - 1) / 2, a * i / 2 + b)
    torch.testing.assert_close(got, want, rtol=0, atol=1e-12)


def test_last_dim_of_a_batch_and_dtypes():
    y = torch.randn(3, 50, generator=torch.Generator().manual_seed(0))
    got = moving_average(y, 5)
    assert got.shape == y.shape and got.dtype == torch.float32
    for row in range(3):
        torch.testing.assert_close(got[row], moving_average(y[row], 5))
    assert moving_average(torch.tensor([1, 2, 4]), 2).tolist() == [1.0, 1.5, 3.0]


@pytest.mark.parametrize("window", [0, -1, 2.5, True])
def test_bad_window(window):
    with pytest.raises(ValueError, match="window"):
        moving_average(torch.ones(4), window)
