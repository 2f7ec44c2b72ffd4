"""The thesis' layer stacks (section 3.2) and its PCA / PCA+ICA baselines (section 4.4)."""

from __future__ import annotations

from torch import nn

from .layers import PCA, SFA, FastICA, Noise, PolynomialExpansion

#: Default noise: 1% of the input's RMS std (relative), as the thesis' small noise that
#: keeps covariances non-singular without visibly changing the slow features.
NOISE_STD = 0.01
RELATIVE_NOISE = True


def sfa_stack(
    layers: int = 5,
    out_features: int = 32,
    noise_std: float = NOISE_STD,
    degree: int = 2,
    relative_noise: bool = RELATIVE_NOISE,
    seed: int | None = None,
) -> nn.Sequential:
    """Noise -> SFA(out) -> [Noise -> PolynomialExpansion(degree) -> SFA(out)] x (layers-1).

    With a seed, the i-th Noise layer uses seed + i (reproducible fits). Every SFA gives at
    most ``out_features`` (``clip=True``): fewer where its input has lower rank (5x5 images).
    """
    if layers < 1:
        raise ValueError(f"sfa_stack: layers must be >= 1, got {layers}")

    def noise(i: int) -> Noise:
        return Noise(noise_std, relative=relative_noise, seed=None if seed is None else seed + i)

    mods: list[nn.Module] = [noise(0), SFA(out_features, clip=True)]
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
