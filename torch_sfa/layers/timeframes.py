"""Time frames (MDP's TimeFramesNode; the thesis' 'time frame', section 4.1)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .arguments import check_int
from .data import check_float


class TimeFrames(nn.Module):
    """Concatenate each sample with its ``frames - 1`` predecessors, ``gap`` steps apart.

    Output step t' holds ``[x[t - (frames-1)*gap], ..., x[t - gap], x[t]]`` (oldest
    first) with t = t' + (frames-1)*gap: shape (..., T - (frames-1)*gap, frames*D).
    It is stateless, so a single-step forward (T smaller than the window
    ``(frames-1)*gap + 1``) raises ValueError: keep a rolling window of recent
    observations yourself (or let the environment render time frames).
    `transform_starts` maps episode starts onto the output time axis for `torch_sfa.fit`.

    Args:
        frames: the number of samples concatenated (>= 1).
        gap: the time steps between them (>= 1).

    Examples:
        ```python
        import torch
        import torch_sfa

        x = torch.arange(5.0)[:, None]  # (T=5, D=1)
        y = torch_sfa.TimeFrames(2)(x)  # (T - 1, 2): each step with its predecessor
        assert y.tolist() == [[0, 1], [1, 2], [2, 3], [3, 4]]
        ```
    """

    def __init__(self, frames: int = 2, gap: int = 1) -> None:
        super().__init__()
        self.frames = check_int("TimeFrames", "frames", frames)
        self.gap = check_int("TimeFrames", "gap", gap)

    @property
    def window(self) -> int:
        return (self.frames - 1) * self.gap + 1

    def forward(self, x: Tensor) -> Tensor:
        name = type(self).__name__
        check_float(name, x)
        if x.ndim < 2:
            raise ValueError(f"{name}: expects (..., T, D) input, got {x.ndim}-D {tuple(x.shape)}")
        t = x.shape[-2]
        if t < self.window:
            raise ValueError(
                f"{name}: needs at least {self.window} time steps (frames={self.frames}, "
                f"gap={self.gap}) along dim -2, got shape {tuple(x.shape)}; it keeps no state "
                "between calls, so pass a window of recent steps"
            )
        out_t = t - self.window + 1
        parts = [x[..., i * self.gap : i * self.gap + out_t, :] for i in range(self.frames)]
        return torch.cat(parts, -1)

    def transform_starts(self, starts: Tensor) -> Tensor:
        """Episode starts on the output time axis: output step t' is marked when any of the
        input steps t' .. t'+window-1 is, i.e. whenever y[t'] - y[t'-1] would mix episodes."""
        if self.window == 1:
            return starts
        return starts.unfold(-1, self.window, 1).any(-1)

    def extra_repr(self) -> str:
        return f"frames={self.frames}, gap={self.gap}"
