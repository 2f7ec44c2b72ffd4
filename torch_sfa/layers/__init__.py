"""Fit/forward layers: SFA, expansions, noise, whitening/PCA, FastICA, time frames."""

from .base import FitLayer, NotFittedError, is_fittable
from .expansion import PolynomialExpansion, QuadraticExpansion
from .ica import FastICA
from .noise import Noise
from .sfa import SFA
from .timeframes import TimeFrames
from .whitening import PCA, Whitening

__all__ = [
    "FitLayer",
    "NotFittedError",
    "is_fittable",
    "SFA",
    "PolynomialExpansion",
    "QuadraticExpansion",
    "Noise",
    "Whitening",
    "PCA",
    "FastICA",
    "TimeFrames",
]
