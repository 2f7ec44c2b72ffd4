"""Fit/forward layers: SFA, expansions, noise, whitening/PCA, FastICA, time frames, temporal
layers (differences, delays, an echo-state reservoir), and the receptive fields of
hierarchical SFA."""

from .base import FitLayer, NotFittedError, is_fittable
from .columns import Columns
from .difference_sfa import DifferenceSFA
from .expansion import PolynomialExpansion, QuadraticExpansion
from .field_sfa import FieldSFA
from .fields import JoinFields, Switchboard
from .ica import FastICA
from .inc_sfa import IncSFA
from .noise import Noise
from .online_sfa import OnlineSFA
from .sfa import SFA
from .temporal import Difference, EchoState, TimeDelay
from .timeframes import TimeFrames
from .whitening import PCA, Whitening

__all__ = [
    "FitLayer",
    "NotFittedError",
    "is_fittable",
    "SFA",
    "OnlineSFA",
    "IncSFA",
    "PolynomialExpansion",
    "QuadraticExpansion",
    "Noise",
    "Whitening",
    "PCA",
    "FastICA",
    "TimeFrames",
    "Difference",
    "DifferenceSFA",
    "TimeDelay",
    "EchoState",
    "Switchboard",
    "JoinFields",
    "Columns",
    "FieldSFA",
]
