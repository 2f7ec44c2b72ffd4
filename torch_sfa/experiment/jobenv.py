"""What a job learns from Hydra: its output dir, its parallel siblings and its swept values.

Each function also works without Hydra (``run(cfg)`` called from Python with
``paths.output_dir`` set), so the experiment stays a plain function of its config.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from torch_sfa.errors import ConfigError


def usable_cores() -> int:
    """Cores this process may run on (a Slurm allocation's, not the whole node's)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _hydra() -> Any | None:
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get() if HydraConfig.initialized() else None


def under_hydra() -> bool:
    return _hydra() is not None


def output_dir(explicit: str | None) -> Path:
    """``paths.output_dir`` when set, else Hydra's runtime output dir (absolute)."""
    if explicit:
        return Path(explicit).expanduser().absolute()
    hc = _hydra()
    if hc is None or not hc.runtime.output_dir:
        raise ConfigError(
            "paths.output_dir", explicit, "must be set when run() is called outside Hydra"
        )
    return Path(hc.runtime.output_dir).absolute()


def launch_dir() -> Path:
    """Where the command was started (Hydra's runtime.cwd), for relative ``paths.outputs``."""
    hc = _hydra()
    return Path(hc.runtime.cwd) if hc is not None and hc.runtime.cwd else Path.cwd()


def outputs_root(outputs: str | None) -> Path:
    """``paths.outputs`` (relative to the launch dir): the root searched by ``resume=true``."""
    root = Path(str(outputs or "outputs")).expanduser()
    return root if root.is_absolute() else launch_dir() / root


def parallel_jobs() -> int:
    """Jobs running at once: the joblib launcher's n_jobs (joblib's -1 = all cores), else 1."""
    hc = _hydra()
    if hc is None or str(hc.mode) != "RunMode.MULTIRUN":
        return 1
    launcher = hc.launcher
    if "joblib" not in str(launcher.get("_target_", "")).lower():
        return 1
    n = int(launcher.get("n_jobs", -1) or -1)
    cores = usable_cores()
    return max(1, n if n > 0 else cores + 1 + n)


def swept_keys() -> list[str]:
    """Config keys set on the command line (``task.image_size=5`` -> ``task.image_size``)."""
    hc = _hydra()
    if hc is None:
        return []
    keys = []
    for override in hc.overrides.task:
        key = override.split("=", 1)[0].lstrip("+~")
        if key and not key.startswith("hydra"):
            keys.append(key)
    return keys
