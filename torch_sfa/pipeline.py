"""Building the experiment's parts from config: environments, the feature stack, and the
module that maps observations to the k standardized policy features.

The policy features are ``PolicyFeatures(stack, index, mean, std)``: the fitted stack (or
identity), then the chosen output columns, then per-column standardization fitted on the
SFA-phase data.  SFA outputs already have unit variance, but the driving force and raw pixels
do not, and a LinearPolicy searched with an isotropic FEM start needs inputs of similar scale.
Per-column scaling (not whitening) keeps each column's meaning, so the correlation table
still names driving-force components.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch import Tensor, nn

from torch_sfa.config_checks import ConfigError, import_target

RESERVED_TASK_KEYS = ("name", "walk")  # task keys that are not environment parameters


def derive_seed(seed: int, *tags: int | str) -> int:
    """A deterministic 31-bit seed for one purpose (e.g. ``derive_seed(0, "rollout", 7)``)."""
    words = [int(seed)] + [t if isinstance(t, int) else zlib.crc32(t.encode()) for t in tags]
    return int(np.random.SeedSequence(words).generate_state(1, np.uint32)[0] >> np.uint32(1))


@contextmanager
def step_threads(cfg: DictConfig, device: torch.device) -> Iterator[None]:
    """Limit torch's CPU threads to ``step_threads`` while stepping environments."""
    before = torch.get_num_threads()
    limit = cfg.get("step_threads")
    if device.type == "cpu" and limit:
        torch.set_num_threads(min(before, int(limit)))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _plain(node: Any) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def env_kwargs(task: DictConfig | Mapping) -> dict[str, Any]:
    """Constructor keyword arguments of the task: every key but `name`; null means default."""
    task = _plain(task)
    return {k: v for k, v in task.items() if k not in RESERVED_TASK_KEYS and v is not None}


ENV_KEYS = ("time_frame", "reuse_buffers")  # constructor keys that are not params fields


def make_env(task: DictConfig | Mapping, num_envs: int, device: torch.device, seed: int) -> Any:
    """The batched environment named by ``task.name`` with the task's parameters.

    Unknown keys and values the environment's params dataclass rejects become a
    ConfigError naming ``task.<key>``.
    """
    from torch_sfa import envs

    name = task["name"]
    cls, params_cls = {
        "pong": (envs.Pong, envs.PongParams),
        "cartpole": (envs.CartPole, envs.CartPoleParams),
    }[name]
    kwargs = env_kwargs(task)
    # Frames rendered into a ring of buffers: fewer page faults; collect() copies them and a
    # rollout uses each observation once, so nothing keeps one past its lifetime.
    kwargs.setdefault("reuse_buffers", True)
    known = {f.name for f in dataclasses.fields(params_cls)} | set(ENV_KEYS)
    for key in kwargs:
        if key not in known:
            raise ConfigError(
                f"task.{key}",
                kwargs[key],
                f"is not a {name} parameter ({', '.join(sorted(known))})",
            )
    try:
        return cls(num_envs, **kwargs, device=device, seed=seed)
    except (TypeError, ValueError) as err:
        match = re.search(r"Params: (\w+) ", str(err))
        key = f"task.{match.group(1)}" if match else f"task ({name})"
        value = kwargs.get(match.group(1)) if match else kwargs
        raise ConfigError(key, value, str(err)) from err


def _call_with(fn: Any, kwargs: dict[str, Any]) -> Any:
    """Call ``fn`` with the kwargs it accepts by name (all of them if it takes **kwargs)."""
    params = inspect.signature(fn).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        kwargs = {k: v for k, v in kwargs.items() if k in params}
    return fn(**kwargs)


def build_stack(features: DictConfig | Mapping, seed: int) -> nn.Module:
    """The unfitted feature stack of ``features.stack`` (identity when it is null).

    ``seed`` reaches the stack's noise layers when the factory takes a ``seed`` argument.
    """
    spec = _plain(features["stack"])
    if spec is None:
        return nn.Identity()
    spec = dict(spec)
    factory = import_target("features.stack._target_", spec.pop("_target_"))
    kwargs = {k: v for k, v in spec.items() if v is not None}
    if "seed" in inspect.signature(factory).parameters and "seed" not in kwargs:
        kwargs["seed"] = seed
    try:
        return factory(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError("features.stack", spec, f"{factory.__name__} rejected it: {err}") from err


def make_optimizer(opt_cfg: DictConfig | Mapping, center: Tensor, seed: int) -> Any:
    """The policy search of ``optimizer._target_`` started at ``center`` (R, n)."""
    spec = dict(_plain(opt_cfg))
    cls = import_target("optimizer._target_", spec.pop("_target_"))
    kwargs = {k: v for k, v in spec.items() if v is not None}
    try:
        return cls(center, **kwargs, seed=seed)
    except (TypeError, ValueError) as err:
        raise ConfigError("optimizer", spec, f"{cls.__name__} rejected it: {err}") from err


class PolicyFeatures(nn.Module):
    """Observations (..., D) -> the k chosen stack outputs, standardized, (..., k).

    ``noise_std`` > 0 adds Gaussian noise (in units of the standardized features) drawn from
    ``self.generator`` when set; the RL phase reseeds it per generation so a resumed run
    draws the same noise.
    """

    def __init__(
        self, stack: nn.Module, index: Tensor, mean: Tensor, std: Tensor, noise_std: float = 0.0
    ) -> None:
        super().__init__()
        self.stack = stack
        self.register_buffer("index", index.long().clone())
        self.register_buffer("mean", mean.clone())
        self.register_buffer("std", std.clone())
        self.noise_std = float(noise_std)
        self.generator: torch.Generator | None = None

    @property
    def out_features(self) -> int:
        return int(self.index.numel())

    def forward(self, x: Tensor) -> Tensor:
        y = self.stack(x)
        y = (y.index_select(-1, self.index) - self.mean) / self.std
        if self.noise_std > 0:
            noise = torch.randn(y.shape, generator=self.generator, device=y.device, dtype=y.dtype)
            y = y + self.noise_std * noise
        return y


def standardization(y: Tensor, enabled: bool, eps: float = 1e-8) -> tuple[Tensor, Tensor]:
    """Per-column mean and std of ``y`` (..., T, K) (ddof 0); constant columns get std 1."""
    flat = y.reshape(-1, y.shape[-1]).double()
    if not enabled:
        return torch.zeros(y.shape[-1], dtype=y.dtype, device=y.device), torch.ones(
            y.shape[-1], dtype=y.dtype, device=y.device
        )
    mean, std = flat.mean(0), flat.std(0, correction=0)
    std = torch.where(std > eps, std, torch.ones_like(std))
    return mean.to(y.dtype), std.to(y.dtype)
