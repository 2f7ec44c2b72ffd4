"""The thesis' layer stacks (section 3.2) and its PCA / PCA+ICA baselines (section 4.4)."""

from __future__ import annotations

from torch import nn

from .layers import PCA, SFA, FastICA, Noise, PolynomialExpansion

#: Noise before the later layers: 1% of the input's RMS std (their inputs are unit-variance
#: SFA outputs), the thesis' small noise that keeps covariances non-singular.
NOISE_STD = 0.01
RELATIVE_NOISE = True
#: Noise on the input images: 0.5% of the frames' total std sqrt(sum_i var_i), i.e. a
#: per-pixel std that grows as sqrt(pixels) x the pixel RMS std.  Tuned on Pong 5x5 ... 50x50
#: (benchmarks/results_sfa_tables.py, docs/results.md): little noise overfits 50x50, much
#: noise wrecks 5x5; scaling with the total spread suits every size.
INPUT_NOISE_STD = 0.005
INPUT_NOISE_RELATIVE = "total"


def sfa_stack(
    layers: int = 5,
    out_features: int = 32,
    noise_std: float = NOISE_STD,
    degree: int = 2,
    relative_noise: bool | str = RELATIVE_NOISE,
    seed: int | None = None,
    input_noise_std: float = INPUT_NOISE_STD,
    input_noise_relative: bool | str = INPUT_NOISE_RELATIVE,
) -> nn.Sequential:
    """Noise -> SFA(out) -> [Noise -> PolynomialExpansion(degree) -> SFA(out)] x (layers-1).

    The first Noise (on the raw input) has its own ``input_noise_std`` /
    ``input_noise_relative``; the others use ``noise_std`` / ``relative_noise``.
    With a seed, the i-th Noise layer uses seed + i (reproducible fits). Every SFA gives at
    most ``out_features`` (``clip=True``): fewer where its input has lower rank (5x5 images).
    """
    if layers < 1:
        raise ValueError(f"sfa_stack: layers must be >= 1, got {layers}")

    def noise(i: int, std: float = noise_std, relative: bool | str = relative_noise) -> Noise:
        return Noise(std, relative=relative, seed=None if seed is None else seed + i)

    first = noise(0, input_noise_std, input_noise_relative)
    mods: list[nn.Module] = [first, SFA(out_features, clip=True)]
    for i in range(1, layers):
        mods += [noise(i), PolynomialExpansion(degree), SFA(out_features, clip=True)]
    return nn.Sequential(*mods)


def pca_stack(out_features: int = 32) -> nn.Sequential:
    """PCA baseline: projection on the (at most out_features) leading principal components."""
    return nn.Sequential(PCA(out_features, clip=True))


def pca_ica_stack(
    out_features: int = 32,
    *,
    fun: str = "logcosh",
    max_iter: int = 1000,
    tol: float = 1e-4,
    seed: int | None = 0,
) -> nn.Sequential:
    """PCA+ICA baseline: PCA reduction to out_features, then symmetric FastICA.

    32 components of image data need more fixed-point iterations than FastICA's default
    200 (non-Gaussianity is weak in most of them), hence max_iter=1000.
    """
    return nn.Sequential(
        PCA(out_features, clip=True),
        FastICA(out_features, fun=fun, max_iter=max_iter, tol=tol, seed=seed, clip=True),
    )
