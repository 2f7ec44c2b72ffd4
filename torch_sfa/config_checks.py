"""Validation of the experiment config before any long work.

`validate(cfg)` checks every key the experiment reads and raises `ConfigError` (a `ValueError`)
whose message starts with the dotted key, e.g. ``task.image_size=0: must be an integer >= 3``,
so a typo on the command line fails in a second, not after the SFA phase.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

TASKS = ("pong", "cartpole")
SOURCES = ("frames", "driving_force")
SELECTS = ("slowest", "first")
K_WORDS = ("auto", "all")


class ConfigError(ValueError):
    """A config value that the experiment cannot run with; the message names the key."""

    def __init__(self, key: str, value: Any, why: str) -> None:
        self.key = key
        super().__init__(f"{key}={value!r}: {why}")


def flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    """Nested mappings -> {"a.b.c": value} (for config tables and config diffs)."""
    if isinstance(node, Mapping):
        out: dict[str, Any] = {}
        for k, v in node.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: node}


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _int_at_least(cfg: DictConfig, key: str, low: int, *, optional: bool = False) -> None:
    v = OmegaConf.select(cfg, key)
    if v is None and optional:
        return
    if not _is_int(v) or v < low:
        raise ConfigError(key, v, f"must be an integer >= {low}")


def _positive(cfg: DictConfig, key: str, *, optional: bool = False, zero: bool = False) -> None:
    v = OmegaConf.select(cfg, key)
    if v is None and optional:
        return
    if not _is_number(v) or v < 0 or (v == 0 and not zero):
        raise ConfigError(key, v, "must be a number >= 0" if zero else "must be a number > 0")


def _bool(cfg: DictConfig, key: str) -> None:
    v = OmegaConf.select(cfg, key)
    if not isinstance(v, bool):
        raise ConfigError(key, v, "must be true or false")


def _one_of(cfg: DictConfig, key: str, choices: tuple[str, ...]) -> None:
    v = OmegaConf.select(cfg, key)
    if v not in choices:
        raise ConfigError(key, v, f"must be one of {', '.join(choices)}")


def import_target(key: str, target: Any) -> Any:
    """Import a dotted `_target_` path, raising ConfigError naming `key` when it fails."""
    if not isinstance(target, str) or "." not in target:
        raise ConfigError(key, target, "must be a dotted import path such as pkg.module.name")
    module_name, _, attr = target.rpartition(".")
    try:
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as err:
        raise ConfigError(key, target, f"cannot be imported ({err})") from err
    if not callable(obj):
        raise ConfigError(key, target, "is not callable")
    return obj


def resolve_device(value: Any) -> torch.device:
    """`auto` -> CUDA when present, else CPU; a CUDA device asked for where there is none fails."""
    if not isinstance(value, str):
        raise ConfigError("device", value, "must be auto, cpu, cuda or cuda:N")
    if value == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(value)
    except RuntimeError as err:
        raise ConfigError("device", value, "must be auto, cpu, cuda or cuda:N") from err
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError("device", value, "CUDA was asked for but torch sees no CUDA device")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ConfigError(
                "device", value, f"only {torch.cuda.device_count()} CUDA device(s) present"
            )
    elif device.type != "cpu":
        raise ConfigError("device", value, "must be auto, cpu, cuda or cuda:N")
    return device


def usable_cores() -> int:
    """Cores this process may run on (a Slurm allocation's, not the whole node's)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def resolve_threads(value: Any, parallel_jobs: int | None) -> int:
    """Torch CPU threads for this job: `auto` shares the cores among parallel jobs."""
    cores = usable_cores()
    if value == "auto":
        return max(1, cores // max(1, parallel_jobs or 1))
    if not _is_int(value) or value < 1:
        raise ConfigError("threads", value, "must be auto or an integer >= 1")
    return value


WALK_KEYS = ("rate", "noise", "retarget_prob", "aim_prob", "aim_spread")


def _check_task(cfg: DictConfig) -> None:
    _one_of(cfg, "task.name", TASKS)
    if cfg.task.name == "pong":
        _int_at_least(cfg, "task.image_size", 3)
        _positive(cfg, "task.paddle_speed")
        for key in ("ball_speed", "paddle_length", "ball_radius"):
            _positive(cfg, f"task.{key}", optional=True)
    else:
        _int_at_least(cfg, "task.width", 3)
        _int_at_least(cfg, "task.height", 3)
    _int_at_least(cfg, "task.max_steps", 1, optional=True)
    _bool(cfg, "task.time_frame")
    walk = cfg.task.get("walk")
    if walk is not None:
        for key in walk:
            if key not in WALK_KEYS:
                raise ConfigError(
                    f"task.walk.{key}", walk[key], f"is not a walk setting {WALK_KEYS}"
                )
        rate, retarget = walk.get("rate"), walk.get("retarget_prob")
        if rate is not None and not (_is_number(rate) and 0 < rate <= 1):
            raise ConfigError("task.walk.rate", rate, "must be a number in (0, 1]")
        if retarget is not None and not (_is_number(retarget) and 0 <= retarget <= 1):
            raise ConfigError("task.walk.retarget_prob", retarget, "must be a number in [0, 1]")
        _positive(cfg, "task.walk.noise", optional=True, zero=True)
        aim = walk.get("aim_prob")
        if aim is not None and not (_is_number(aim) and 0 <= aim <= 1):
            raise ConfigError("task.walk.aim_prob", aim, "must be a number in [0, 1]")
        if aim and cfg.task.name != "pong":
            raise ConfigError(
                "task.walk.aim_prob", aim, "must be 0 or null: only Pong has a ball to aim at"
            )
        _positive(cfg, "task.walk.aim_spread", optional=True, zero=True)


def _check_features(cfg: DictConfig) -> None:
    f = cfg.features
    if not isinstance(f.get("name"), str):
        raise ConfigError("features.name", f.get("name"), "must be a string")
    _one_of(cfg, "features.source", SOURCES)
    _one_of(cfg, "features.select", SELECTS)
    _bool(cfg, "features.standardize")
    _positive(cfg, "features.rl_noise_std", zero=True)
    k = f.get("k")
    if not (k in K_WORDS or (_is_int(k) and k >= 1)):
        raise ConfigError("features.k", k, "must be an integer >= 1, auto or all")
    stack = f.get("stack")
    if stack is not None:
        if not isinstance(stack, Mapping) or "_target_" not in stack:
            raise ConfigError("features.stack", stack, "must be null or a mapping with _target_")
        import_target("features.stack._target_", stack["_target_"])
        out = stack.get("out_features")
        if out is not None and (not _is_int(out) or out < 1):
            raise ConfigError("features.stack.out_features", out, "must be an integer >= 1")
        if _is_int(k) and _is_int(out) and k > out:
            raise ConfigError(
                "features.k",
                k,
                f"is larger than the {out} features fitted (features.stack.out_features={out})",
            )


def episodes_per_generation(rl: Mapping) -> int:
    """Episodes each search plays per generation: ``rl.popsize x rl.episodes_per_sample``
    (``rl.episodes`` must be a multiple of it)."""
    return int(rl["popsize"]) * int(rl.get("episodes_per_sample", 1))


def _check_rl(cfg: DictConfig) -> None:
    for key in ("runs", "episodes", "popsize", "episodes_per_sample", "checkpoint_every"):
        _int_at_least(cfg, f"rl.{key}", 1)
    _int_at_least(cfg, "rl.max_steps", 1, optional=True)
    _int_at_least(cfg, "rl.stop_after_episodes", 1, optional=True)
    _bool(cfg, "rl.bias")
    per_generation = episodes_per_generation(cfg.rl)
    if cfg.rl.episodes % per_generation:
        raise ConfigError(
            "rl.episodes",
            cfg.rl.episodes,
            f"must be a multiple of rl.popsize x rl.episodes_per_sample = {per_generation}"
            " (each generation plays that many episodes per run)",
        )
    opt = cfg.get("optimizer")
    if not isinstance(opt, Mapping) or "_target_" not in opt:
        raise ConfigError("optimizer", opt, "must be a mapping with _target_ (see conf/optimizer)")
    import_target("optimizer._target_", opt["_target_"])


def _check_collect(cfg: DictConfig) -> None:
    _int_at_least(cfg, "collect.envs", 1)
    _int_at_least(cfg, "collect.frames", 1)
    _int_at_least(cfg, "analysis.frames", 1)
    for key in ("collect.frames", "analysis.frames"):
        if OmegaConf.select(cfg, key) // cfg.collect.envs < 2:
            raise ConfigError(
                key,
                OmegaConf.select(cfg, key),
                f"gives fewer than 2 frames per environment (collect.envs={cfg.collect.envs})",
            )


def validate(cfg: DictConfig) -> torch.device:
    """Check the whole config; return the torch device it asks for.

    Checks that need an environment (k against the input width) are in `check_k`.
    """
    missing = [key for key in ("task", "features", "optimizer", "collect", "rl") if key not in cfg]
    if missing:
        raise ConfigError(missing[0], None, "is missing from the config")
    _int_at_least(cfg, "seed", 0)
    if not (isinstance(cfg.resume, (bool, str))):
        raise ConfigError("resume", cfg.resume, "must be true, false or a checkpoint path")
    _check_task(cfg)
    _check_features(cfg)
    _check_collect(cfg)
    _check_rl(cfg)
    for key in ("logging.progress", "logging.figures"):
        _bool(cfg, key)
    _int_at_least(cfg, "logging.frames", 0)
    _int_at_least(cfg, "step_threads", 1, optional=True)
    if cfg.threads != "auto":
        resolve_threads(cfg.threads, None)
    return resolve_device(cfg.device)


def check_k(k: Any, available: int, *, key: str = "features.k", what: str = "features") -> None:
    """Fail when an integer k asks for more features than the pipeline gives."""
    if _is_int(k) and k > available:
        raise ConfigError(key, k, f"is larger than the {available} {what} fitted")
