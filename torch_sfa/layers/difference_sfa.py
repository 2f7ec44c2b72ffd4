"""`DifferenceSFA`: the slow features of a signal's time differences, beside the signal.

Slow features of single frames are positions (ball x, paddle); their time differences are
velocities, but each difference is noisy and mixes several objects. SFA on the differences
alone makes the *slowest* direction of the velocity space come out first: a ball's
direction changes only at a bounce, so it is the slowest thing in the differences, while
positions are the slowest thing in the signal itself (docs/results.md, "Temporal features
(issue 15)"). SFA on ``[y, dy]`` together keeps positions first, which is why this is a
layer of its own and not `Difference` followed by `SFA`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from .arguments import check_int
from .sfa import SFA, SFAStats
from .temporal import OneStepDifference, time_difference

__all__ = ["DifferenceSFA"]


class DifferenceSFA(OneStepDifference, SFA):
    """``[x_t[..., :keep], SFA(x_t - x_(t-1))]``: the first ``keep`` input features (None:
    all), then the ``out_features`` slowest linear features of the input's time differences.

    The fit is `SFA`'s on the differences (0 at t=0 and at each episode start; the SFA's
    own time differences skip the starts), with its statistics, rank rule and buffers, on
    the input as an eval-mode stack gives it (``fit_on_clean_input``, `torch_sfa.fitting`);
    forward differences its input the same way, so it needs whole sequences (..., T, D)
    and their ``episode_starts``, and ``step`` keeps the previous input for rollouts (a
    temporal layer, `torch_sfa.layers.temporal`). Output ``(..., T, keep + out_features)``.

    Args:
        out_features: slow features of the differences (the slowest first).
        keep: leading input features passed through (a thesis stack's k slowest); None:
            all of them.
        clip: keep at most ``out_features`` even where the rank allows more (`SFA`).
        rank_tol: `SFA`'s rank tolerance.
        matmul_dtype: the dtype of the chunk products (`SFA`).
        lags: `SFA`'s tie-breaking lags of the differences: directions that flip equally
            often (a ball's x and y directions) come out as any rotation of each other
            without them.
    """

    #: `torch_sfa.fit` fits it on the features as served: the thesis noise before it off.
    #: The noise regularises the stack's own layers, but its independent draws per frame
    #: make the time differences of noisy outputs mostly noise (docs/results.md).
    fit_on_clean_input = True

    def __init__(
        self,
        out_features: int,
        keep: int | None = 0,
        *,
        clip: bool = True,
        rank_tol: float = 1e-10,
        matmul_dtype: torch.dtype = torch.float64,
        lags: Sequence[int] = (),
    ) -> None:
        name = type(self).__name__
        super().__init__(
            check_int(name, "out_features", out_features),
            clip=clip,
            rank_tol=rank_tol,
            matmul_dtype=matmul_dtype,
            lags=lags,
        )
        self.keep = None if keep is None else check_int(name, "keep", keep, low=0)

    def _start_stats(self, x: Tensor) -> SFAStats:
        return super()._start_stats(time_difference(x, None))

    def _accumulate(self, x: Tensor, starts: Tensor | None) -> None:
        super()._accumulate(time_difference(x, starts), starts)

    def _check_keep(self, x: Tensor) -> None:
        if self.keep is not None and self.keep > x.shape[-1]:
            raise ValueError(
                f"{type(self).__name__}: keep={self.keep} is more than the input's "
                f"{x.shape[-1]} features"
            )

    def _out(self, x: Tensor, d: Tensor) -> Tensor:
        self._check_keep(x)
        return torch.cat((x[..., : self.keep], SFA.forward(self, d)), -1)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, keep={self.keep}"
