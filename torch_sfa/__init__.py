"""torch_sfa: Slow Feature Analysis as fit/forward PyTorch modules."""

from .analysis import best_correlations, correlation, slowness
from .fitting import fit
from .layers import (
    PCA,
    SFA,
    Difference,
    EchoState,
    FastICA,
    FieldSFA,
    FitLayer,
    JoinFields,
    Noise,
    NotFittedError,
    OnlineSFA,
    PolynomialExpansion,
    QuadraticExpansion,
    Switchboard,
    TimeDelay,
    TimeFrames,
    Whitening,
    is_fittable,
)
from .stacks import hsfa_stack, pca_ica_stack, pca_stack, sfa_stack

__all__ = [
    "SFA",
    "OnlineSFA",
    "PolynomialExpansion",
    "QuadraticExpansion",
    "Noise",
    "Whitening",
    "PCA",
    "FastICA",
    "TimeFrames",
    "Difference",
    "TimeDelay",
    "EchoState",
    "Switchboard",
    "JoinFields",
    "FieldSFA",
    "FitLayer",
    "NotFittedError",
    "fit",
    "is_fittable",
    "slowness",
    "correlation",
    "best_correlations",
    "sfa_stack",
    "pca_stack",
    "pca_ica_stack",
    "hsfa_stack",
]
