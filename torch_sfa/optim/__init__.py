"""Black-box optimizers over policy parameters: FEM and a stochastic hill climber."""

from .fem import DEFAULTS, FEM, PYBRAIN, FEMState, fem_ask, fem_init, fem_tell
from .hill_climber import HCState, HillClimber, hc_ask, hc_init, hc_tell
from .shaping import rank_utilities, top_linear, window_utility

__all__ = [
    "DEFAULTS",
    "FEM",
    "FEMState",
    "HCState",
    "HillClimber",
    "PYBRAIN",
    "fem_ask",
    "fem_init",
    "fem_tell",
    "hc_ask",
    "hc_init",
    "hc_tell",
    "rank_utilities",
    "top_linear",
    "window_utility",
]
