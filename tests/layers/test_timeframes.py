"""TimeFrames: layout, length and episode starts on its output axis."""

import pytest
import torch

from torch_sfa import SFA, TimeFrames, fit


def test_layout_oldest_first():
    x = torch.arange(12.0).reshape(6, 2)
    y = TimeFrames(frames=3, gap=2)(x)
    assert y.shape == (2, 6)
    assert y[0].tolist() == [0.0, 1.0, 4.0, 5.0, 8.0, 9.0]
    assert y[1].tolist() == [2.0, 3.0, 6.0, 7.0, 10.0, 11.0]


def test_single_step_raises():
    with pytest.raises(ValueError, match="TimeFrames.*at least 2"):
        TimeFrames()(torch.zeros(3, 1, 4))


def test_transform_starts():
    starts = torch.tensor([True, False, False, True, False, False, False])
    out = TimeFrames(frames=2, gap=1).transform_starts(starts)
    assert out.tolist() == [True, False, True, True, False, False]


def test_fit_trims_starts_consistently():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(300, 3, generator=g, dtype=torch.float64).cumsum(0)
    starts = torch.zeros(300, dtype=torch.bool)
    starts[[100, 200]] = True
    model = fit(torch.nn.Sequential(TimeFrames(2), SFA()), x, episode_starts=starts)
    # reference: frames built per episode, so no frame or difference crosses a start
    tf = TimeFrames(2)
    ref = SFA().fit([tf(x[:100]), tf(x[100:200]), tf(x[200:])])
    torch.testing.assert_close(model[1].delta, ref.delta, rtol=0.05, atol=1e-3)
    assert model[1].in_features == 6
