"""The thesis' layer stacks (section 3.2), its PCA / PCA+ICA baselines (section 4.4), and
the hierarchical network for large frames (`hsfa_stack`, defined in `torch_sfa.hsfa`).

Each factory checks its own arguments first, so a bad value raises `ArgumentError` with
the factory as owner and the factory's argument name (the config key), not a layer's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from torch import nn

from .hsfa import hsfa_stack
from .layers import PCA, SFA, FastICA, Noise, PolynomialExpansion
from .layers.arguments import (
    check_choice,
    check_int,
    check_lag_outputs,
    check_lags,
    check_matmul_dtype,
    check_nonnegative,
    check_positive,
    check_seed,
)
from .layers.ica import FUNS
from .layers.noise import Relative, relative_mode

__all__ = ["sfa_stack", "pca_stack", "pca_ica_stack", "hsfa_stack"]

#: Noise before the later layers: 1% of the input's RMS std (their inputs are unit-variance
#: SFA outputs), the thesis' small noise that keeps covariances non-singular.
NOISE_STD = 0.01
NOISE_RELATIVE: Relative = "feature"
#: Noise on the input images: 0.5% of the frames' total std sqrt(sum_i var_i), i.e. a
#: per-pixel std that grows as sqrt(pixels) x the pixel RMS std (see docs/results.md):
#: little noise overfits large images, much noise wrecks 5x5; scaling with the total
#: spread suits every size.
INPUT_NOISE_STD = 0.005
INPUT_NOISE_RELATIVE: Relative = "total"


def sfa_stack(
    layers: int = 5,
    out_features: int = 32,
    noise_std: float = NOISE_STD,
    degree: int = 2,
    noise_relative: Relative | bool = NOISE_RELATIVE,
    seed: int | None = None,
    input_noise_std: float = INPUT_NOISE_STD,
    input_noise_relative: Relative | bool = INPUT_NOISE_RELATIVE,
    matmul_dtype: str = "float32",
    top_lags: Sequence[int] = (),
    top_lag_outputs: int | None = None,
) -> nn.Sequential:
    """Noise -> SFA(out) -> [Noise -> PolynomialExpansion(degree) -> SFA(out)] x (layers-1).

    The first Noise (on the raw input) has its own ``input_noise_std`` /
    ``input_noise_relative``; the others use ``noise_std`` / ``noise_relative`` (each a
    `Noise` ``relative`` choice: "none", "feature", "total", or False/True). With a seed,
    the i-th Noise layer uses seed + i (reproducible fits); None uses torch's global RNG.
    Every SFA gives at most ``out_features`` (``clip=True``): fewer where its input has
    lower rank (5x5 images). Their chunk products are float32 by default (``matmul_dtype``;
    the sums stay float64): twice as fast as float64 on image data, and the input noise
    the stack adds is far above their rounding (docs/results.md, "Layers: rank decisions
    and fit speed", for the accuracy against a float64 fit).

    Args:
        layers: the number of SFA layers (>= 1); all but the first follow an expansion.
        out_features: the features of every SFA layer (32 in the thesis).
        noise_std: the noise before every later layer (1% of the RMS std by default).
        degree: the degree of the expansions.
        noise_relative: how ``noise_std`` scales (`Noise`'s ``relative``).
        seed: seed of the noise layers; None: torch's global RNG.
        input_noise_std: the noise on the raw input (0.5% of its total std by default).
        input_noise_relative: how ``input_noise_std`` scales.
        matmul_dtype: ``"float32"`` or ``"float64"``: the SFA layers' chunk products.
        top_lags: the last SFA layer's ``lags`` (`SFA`): its outputs rotated among
            themselves so that equally slow ones are split by their lagged covariances
            (cart-pole: the pole's angle, mixed into several outputs otherwise); empty: none.
        top_lag_outputs: how many of the last SFA's slowest outputs the lags rotate (its
            ``lag_outputs``); None: all.

    Returns:
        An unfitted ``nn.Sequential`` mapping ``(..., T, D)`` to ``(..., T, out_features)``.

    Raises:
        torch_sfa.errors.ArgumentError: a bad argument, with owner ``"sfa_stack"`` and the
            argument's name.

    Examples:
        ```python
        import torch
        import torch_sfa

        stack = torch_sfa.sfa_stack(layers=2, out_features=8, seed=0)
        x = torch.rand(4, 300, 25).cumsum(1)  # 4 sequences of 300 frames of 5x5 pixels
        torch_sfa.fit(stack, x)
        assert stack(x).shape == (4, 300, 8)
        ```
    """
    settings = ThesisStack.checked(
        "sfa_stack",
        layers,
        out_features,
        noise_std,
        degree,
        noise_relative,
        seed,
        input_noise_std,
        input_noise_relative,
    )
    dtype = check_matmul_dtype("sfa_stack", "matmul_dtype", matmul_dtype)
    lags = check_lags("sfa_stack", top_lags, "top_lags")
    lag_outputs = check_lag_outputs("sfa_stack", top_lag_outputs, lags, "top_lag_outputs")
    stack = settings.build(lambda: SFA(settings.out_features, clip=True, matmul_dtype=dtype))
    if lags:
        stack[-1] = SFA(
            settings.out_features,
            clip=True,
            matmul_dtype=dtype,
            lags=lags,
            lag_outputs=lag_outputs,
        )
    return stack


class ThesisStack(NamedTuple):
    """The thesis stack's checked settings (`sfa_stack`'s arguments) and its builder, so a
    variant (`torch_sfa.online.online_sfa_stack`) changes only the SFA layer it puts in."""

    layers: int
    out_features: int
    noise_std: float
    degree: int
    noise_relative: Relative
    seed: int | None
    input_noise_std: float
    input_noise_relative: Relative

    @classmethod
    def checked(
        cls,
        owner: str,
        layers: Any,
        out_features: Any,
        noise_std: Any,
        degree: Any,
        noise_relative: Any,
        seed: Any,
        input_noise_std: Any,
        input_noise_relative: Any,
    ) -> ThesisStack:
        """The settings, each checked with ``owner`` named in its `ArgumentError`."""
        return cls(
            check_int(owner, "layers", layers),
            check_int(owner, "out_features", out_features),
            check_nonnegative(owner, "noise_std", noise_std),
            check_int(owner, "degree", degree),
            relative_mode(owner, "noise_relative", noise_relative),
            check_seed(owner, "seed", seed),
            check_nonnegative(owner, "input_noise_std", input_noise_std),
            relative_mode(owner, "input_noise_relative", input_noise_relative),
        )

    def build(self, sfa: Callable[[], nn.Module]) -> nn.Sequential:
        """Noise -> sfa() -> [Noise -> PolynomialExpansion -> sfa()] x (layers - 1); the
        i-th Noise seeded with seed + i."""

        def noise(i: int, std: float, relative: Relative) -> Noise:
            seed = None if self.seed is None else self.seed + i
            return Noise(std, relative=relative, seed=seed)

        mods: list[nn.Module] = [noise(0, self.input_noise_std, self.input_noise_relative), sfa()]
        for i in range(1, self.layers):
            mods += [
                noise(i, self.noise_std, self.noise_relative),
                PolynomialExpansion(self.degree),
                sfa(),
            ]
        return nn.Sequential(*mods)


def pca_stack(out_features: int = 32) -> nn.Sequential:
    """PCA baseline: projection on the (at most out_features) leading principal components.

    Returns:
        An unfitted ``nn.Sequential(PCA(out_features, clip=True))``.
    """
    out_features = check_int("pca_stack", "out_features", out_features)
    return nn.Sequential(PCA(out_features, clip=True))


def pca_ica_stack(
    out_features: int = 32,
    *,
    fun: str = "logcosh",
    max_iter: int = 1000,
    tol: float = 1e-4,
    seed: int | None = None,
) -> nn.Sequential:
    """PCA+ICA baseline: PCA reduction to out_features, then symmetric FastICA.

    32 components of image data need more fixed-point iterations than FastICA's default
    200 (non-Gaussianity is weak in most of them), hence max_iter=1000. ``seed`` draws
    FastICA's start (None: fresh entropy, not reproducible).

    Args:
        out_features: the components kept by PCA and unmixed by FastICA.
        fun: FastICA's contrast (``"logcosh"``, ``"tanh"``, ``"pow3"``, ``"cube"``).
        max_iter: FastICA's most iterations.
        tol: FastICA's tolerance.
        seed: seed of FastICA's start.

    Returns:
        An unfitted ``nn.Sequential(PCA, FastICA)``.
    """
    owner = "pca_ica_stack"
    out_features = check_int(owner, "out_features", out_features)
    fun = check_choice(owner, "fun", fun, tuple(FUNS))
    max_iter = check_int(owner, "max_iter", max_iter)
    tol = check_positive(owner, "tol", tol)
    seed = check_seed(owner, "seed", seed)
    return nn.Sequential(
        PCA(out_features, clip=True),
        FastICA(out_features, fun=fun, max_iter=max_iter, tol=tol, seed=seed, clip=True),
    )
