"""Shared helpers of the end-to-end tests: composing configs and tiny in-process runs."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, open_dict

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf"

#: The tiny run of the tests: the smoke preset on 5x5 Pong, no figures.
TINY_BASE = ["experiment=smoke", "task.image_size=5", "logging.figures=false"]
#: A smaller SFA stack for the tiny runs (only for features with an sfa_stack).
TINY_STACK = {"layers": 2, "out_features": 16}
#: The same as command-line overrides (the default features, sfa).
TINY = [*TINY_BASE, *(f"features.stack.{k}={v}" for k, v in TINY_STACK.items())]


def compose_cfg(overrides: list[str] | None = None, *, hydra: bool = False) -> DictConfig:
    """The config train.py would see for these overrides (hydra node only on request)."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides or []), return_hydra_config=hydra)


def tiny_cfg(tmp_path: Path, *extra: str) -> DictConfig:
    """A tiny config whose outputs go to ``tmp_path`` (run() outside Hydra)."""
    cfg = compose_cfg([*TINY_BASE, *extra])
    with open_dict(cfg):
        stack = cfg.features.stack
        if stack is not None and str(stack._target_).endswith("sfa_stack"):
            for key, value in TINY_STACK.items():
                if not any(e.startswith(f"features.stack.{key}=") for e in extra):
                    stack[key] = value
        cfg.paths.output_dir = str(tmp_path)
        cfg.paths.outputs = str(tmp_path.parent)
    return cfg


@pytest.fixture
def tiny(tmp_path: Path):
    """Factory: ``tiny(*overrides)`` -> a config writing to a fresh dir under tmp_path."""
    counter = iter(range(1000))

    def make(*extra: str, name: str | None = None) -> DictConfig:
        out = tmp_path / (name or f"job{next(counter)}")
        return tiny_cfg(out, *extra)

    return make
