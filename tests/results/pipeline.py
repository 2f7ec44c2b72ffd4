"""The SFA phase of ``train.py`` for the result tests: the real config, built, and the phase
functions, so a test measures what a run measures (no second set of walks, stacks or envs)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hydra import compose, initialize_config_dir
from torch import nn

from torch_sfa.experiment import Experiment, build
from torch_sfa.experiment.features import PolicyFeatures
from torch_sfa.experiment.sfa_phase import (
    Data,
    SfaAnalysis,
    experiment_policy_features,
    experiment_walk_data,
    fit_stack,
    make_stack,
)

CONF = Path(__file__).resolve().parents[2] / "conf"


def experiment(*overrides: str) -> Experiment:
    """``build`` of the config ``python train.py <overrides>`` composes (nothing is written)."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[*overrides, f"paths.output_dir={tempfile.gettempdir()}"])
    return build(cfg)


def walk_data(exp: Experiment, tag: str = "collect", frames: int | None = None) -> Data:
    """The task's random-walk data as a run collects it (``experiment_walk_data``)."""
    return experiment_walk_data(exp, tag, frames)


def fitted_stack(exp: Experiment, train: Data) -> nn.Module:
    """The experiment's stack (seeded as in a run), fitted on ``train``."""
    stack = make_stack(exp)
    fit_stack(stack, train)
    return stack


def policy_features(
    exp: Experiment, stack: nn.Module, train: Data, fresh: Data
) -> tuple[PolicyFeatures, SfaAnalysis]:
    """``fit_policy_features`` with the experiment's feature settings."""
    return experiment_policy_features(exp, stack, train, fresh)
