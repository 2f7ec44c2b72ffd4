"""checkpoint.pt: saving, finding and checking the state a run continues from.

A checkpoint holds the resolved config, the fitted pipeline (stack state_dict plus the
selection and standardization buffers), the SFA-phase analysis, the optimizer state, the RL
history (returns, optimizer statistics, step counts, timings) and the RNG states.  Every
random draw of the RL phase is seeded from ``seed`` and the generation number, so continuing
from generation g reproduces an uninterrupted run exactly.

``resume=true`` looks for ``checkpoint.pt`` in the job's own output dir first (when
``hydra.run.dir`` points at an old run), then for the newest checkpoint under
``paths.outputs`` whose config matches this job's; ``resume=<path>`` names a checkpoint
file or a run directory.
"""

from __future__ import annotations

import os
import random
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from torch_sfa.config_checks import ConfigError, episodes_per_generation, flatten

FILENAME = "checkpoint.pt"
VERSION = 1
# Keys that may differ between an interrupted run and its continuation.
IGNORED_KEYS = (
    "resume",
    "device",
    "threads",
    "paths",
    "logging",
    "rl.stop_after_episodes",
    "rl.checkpoint_every",
    "step_threads",
    "rl.episodes",  # a finished run may be continued for more episodes
)


def save(path: Path, payload: dict[str, Any]) -> None:
    """Write atomically (temporary file, then rename) so a kill never leaves half a file."""
    payload = {"version": VERSION, "rng": rng_state(), **payload}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load(path: Path) -> dict[str, Any]:
    """Load a checkpoint written by `save` onto the CPU (the parts move to the run's device).

    A trusted file: it holds plain Python objects besides tensors.  RNG states must stay
    CPU byte tensors, hence no map_location to the device here.
    """
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(ckpt, Mapping) or ckpt.get("version") != VERSION:
        raise ConfigError("resume", str(path), f"is not a version-{VERSION} torch_sfa checkpoint")
    return dict(ckpt)


def rng_state() -> dict[str, Any]:
    state = {"torch": torch.get_rng_state(), "python": random.getstate()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"].cpu())
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])


def config_diff(saved: Mapping, current: Mapping) -> list[str]:
    """Dotted keys whose values differ, ignoring `IGNORED_KEYS` (and their sub-keys)."""
    a, b = flatten(saved), flatten(current)

    def ignored(key: str) -> bool:
        return any(key == k or key.startswith(k + ".") for k in IGNORED_KEYS)

    return sorted(k for k in a.keys() | b.keys() if not ignored(k) and a.get(k) != b.get(k))


def _peek_config(path: Path) -> Mapping | None:
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception:  # unreadable or half-written: not a candidate
        return None
    return ckpt.get("config") if isinstance(ckpt, Mapping) else None


def find(resume: bool | str, config: Mapping, output_dir: Path, outputs_root: Path) -> Path | None:
    """The checkpoint to continue from, or None to start afresh (see the module docstring)."""
    if resume is False:
        return None
    if isinstance(resume, str) and resume.lower() not in ("true", "false"):
        path = Path(resume).expanduser()
        path = path / FILENAME if path.is_dir() else path
        if not path.is_file():
            raise ConfigError("resume", resume, "no checkpoint file there")
        return path
    if isinstance(resume, str) and resume.lower() == "false":
        return None
    own = output_dir / FILENAME
    if own.is_file():
        return own
    candidates = sorted(
        (p for p in outputs_root.rglob(FILENAME) if p.parent != output_dir),
        key=lambda p: p.stat().st_mtime,
        reverse=True,
    )
    for path in candidates:
        saved = _peek_config(path)
        if saved is not None and not config_diff(saved, config):
            return path
    return None


def check_compatible(ckpt: Mapping, config: Mapping, path: Path) -> None:
    """Fail, naming the keys, when the checkpoint was written by a different experiment."""
    diff = config_diff(ckpt["config"], config)
    if diff:
        old, new = flatten(ckpt["config"]), flatten(config)
        shown = ", ".join(f"{k} (checkpoint {old.get(k)!r}, now {new.get(k)!r})" for k in diff[:5])
        raise ConfigError("resume", str(path), f"was written with a different config: {shown}")
    done = int(ckpt["rl"]["generation"]) * episodes_per_generation(config["rl"])
    if done > int(config["rl"]["episodes"]):
        raise ConfigError(
            "rl.episodes", config["rl"]["episodes"], f"is below the {done} episodes already done"
        )
