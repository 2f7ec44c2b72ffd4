"""torch_sfa.fit: layer by layer, streaming, episode starts, stacks."""

import torch
from torch import nn

from torch_sfa import SFA, Noise, QuadraticExpansion, fit, sfa_stack

from .conftest import random_walk


def _stack():
    return nn.Sequential(SFA(4), QuadraticExpansion(), SFA(3))


def test_layer_by_layer_equals_manual():
    x = random_walk(500, 6, seed=0, batch=2)
    model = fit(_stack(), x)
    assert not model.training
    first = SFA(4).fit(x)
    second = SFA(3).fit(QuadraticExpansion()(first(x)))
    torch.testing.assert_close(model(x), second(QuadraticExpansion()(first(x))))


def test_stream_equals_in_memory_and_reruns_prefix():
    x = random_walk(600, 5, seed=1)
    starts = torch.zeros(600, dtype=torch.bool)
    starts[[150, 420]] = True
    calls = []

    def stream():
        calls.append(1)
        return ((x[a : a + 200], starts[a : a + 200]) for a in range(0, 600, 200))

    streamed = fit(_stack(), stream, cache_bytes=0)
    memory = fit(_stack(), [x[:200], x[200:400], x[400:]], episode_starts=list(starts.split(200)))
    assert len(calls) == 2  # once per fittable layer
    torch.testing.assert_close(streamed(x), memory(x))
    calls.clear()
    kept = fit(_stack(), stream)  # the second layer's input (600 x 5 floats) fits the cache
    assert len(calls) == 2  # the first layer's pass, then the kept pass (its first chunk sizes it)
    torch.testing.assert_close(kept(x), memory(x))


def test_noise_acts_while_fitting_only():
    x = torch.cat([random_walk(400, 3, seed=2), torch.zeros(400, 2, dtype=torch.float64)], -1)
    model = fit(nn.Sequential(Noise(0.1, seed=0), SFA(5)), x)
    assert int(model[1].rank_deficit) == 0  # noise filled the constant columns
    assert not model[0].training
    torch.testing.assert_close(model(x), model(x))


def test_nested_sequential_and_single_layer():
    x = random_walk(300, 4, seed=3)
    nested = fit(nn.Sequential(nn.Sequential(SFA(3)), nn.Identity(), SFA(2)), x)
    assert nested[2].in_features == 3
    single = fit(SFA(2), x)
    assert isinstance(single, SFA) and single.is_fitted


def test_sfa_stack_structure_and_fit():
    stack = sfa_stack(layers=3, out_features=8, seed=0)
    kinds = [type(m).__name__ for m in stack]
    assert kinds == ["Noise", "SFA", "Noise", "PolynomialExpansion", "SFA"] + [
        "Noise",
        "PolynomialExpansion",
        "SFA",
    ]
    x = torch.rand(2, 400, 25)
    fit(stack, x)
    y = stack(x)
    assert y.shape == (2, 400, 8) and y.dtype == torch.float32
    deltas = stack[-1].delta
    assert bool((deltas[1:] >= deltas[:-1]).all())


def test_in_memory_fit_leaves_user_chunks_alone_and_streams_timeframes():
    from torch_sfa import TimeFrames

    x = random_walk(400, 3, seed=4)
    chunks = [x[:200], x[200:]]
    fit(nn.Sequential(Noise(0.1, seed=0), SFA(2)), chunks)
    assert chunks[0] is not None and chunks[0].data_ptr() == x.data_ptr()
    starts = torch.zeros(400, dtype=torch.bool)
    starts[150] = True

    def stream():
        return iter([(x[:200], starts[:200]), (x[200:], starts[200:])])

    model = nn.Sequential(TimeFrames(2), SFA(4), QuadraticExpansion(), SFA(2))
    streamed = fit(model, stream)
    memory = fit(
        nn.Sequential(TimeFrames(2), SFA(4), QuadraticExpansion(), SFA(2)),
        [x[:200], x[200:]],
        episode_starts=[starts[:200], starts[200:]],
    )
    torch.testing.assert_close(streamed(x), memory(x))


def test_on_layer_is_called_once_per_fitted_layer_in_order():
    x = random_walk(300, 4, seed=7)
    stack = nn.Sequential(SFA(3), QuadraticExpansion(), SFA(2))
    seen = []
    fit(stack, x, on_layer=lambda i, m: seen.append((i, type(m).__name__, m.is_fitted)))
    assert seen == [(0, "SFA", True), (2, "SFA", True)]
    seen.clear()
    fit(stack, lambda: iter([x[:150], x[150:]]), on_layer=lambda i, m: seen.append(i))
    assert seen == [0, 2]


def test_stream_passes_redraw_the_same_noise():
    """Each pass of a streamed fit is reseeded: a one-chunk stream fits what memory fits,
    noise layers included (else later layers see other noise than their prefix did)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 300, 6, generator=g, dtype=torch.float64).cumsum(1)

    def stack() -> nn.Sequential:
        return nn.Sequential(
            Noise(0.3, relative="feature", seed=5),
            SFA(4),
            Noise(0.3, seed=6),
            QuadraticExpansion(),
            SFA(3),
        )

    memory = fit(stack(), x)
    streamed = fit(stack(), lambda: iter([x]))
    torch.testing.assert_close(streamed(x), memory(x), rtol=1e-12, atol=1e-12)


class _Recorder(SFA):
    """An SFA that keeps the chunks it was fitted on."""

    def __init__(self, clean: bool) -> None:
        super().__init__(2)
        self.fit_on_clean_input = clean
        self.seen: list[torch.Tensor] = []

    def partial_fit(self, chunk, episode_starts=None):
        self.seen.append(chunk.clone())
        return super().partial_fit(chunk, episode_starts)


def _noisy_stack(clean: bool) -> nn.Sequential:
    return nn.Sequential(
        Noise(0.5, seed=3),
        SFA(4),
        Noise(0.5, seed=4),
        _Recorder(clean),
        Noise(0.5, seed=5),
        _Recorder(False),
    )


def test_a_clean_input_layer_is_fitted_without_the_noise_before_it():
    x = random_walk(400, 5, seed=4, batch=2)
    for data in (x, lambda: iter([x[:1], x[1:]])):  # in memory, and a stream
        noisy = fit(_noisy_stack(clean=False), data)
        clean = fit(_noisy_stack(clean=True), data)
        # the same first SFA: the noise before it still acts while it is fitted
        torch.testing.assert_close(clean[1].projection, noisy[1].projection)
        # the clean recorder saw the first SFA's eval outputs, the other one noisy ones
        torch.testing.assert_close(torch.cat(clean[3].seen), clean[1](x))
        assert (torch.cat(noisy[3].seen) - noisy[1](x)).abs().max() > 0.1
        # after it the noise is back on: the last layer sees noisy inputs in both fits
        last_in = clean[3](clean[1](x))
        assert (torch.cat(clean[5].seen) - last_in).abs().max() > 0.1
