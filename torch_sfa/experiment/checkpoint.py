"""checkpoint.pt and its sidecar checkpoint.json: saving, finding and loading safely.

A checkpoint holds only tensors and plain values (dicts, lists, str, numbers, bool, None):
the resolved config, the fitted pipeline (stack state_dict plus the selection and
standardization buffers), the SFA-phase analysis (``SfaAnalysis.state_dict()``: a copy of a
few frames, never the training data, so its size does not grow with ``collect.frames``), the
optimizer state, the RL history and the RNG states. It is read with
``torch.load(weights_only=True)``, which unpickles nothing but those: a planted or received
file cannot run code. ``checkpoint.json`` beside it repeats the config and the generation;
``resume=true`` finds candidates by reading those JSON files, never by unpickling.

Every random draw of the RL phase is seeded from ``seed`` and the generation number, so
continuing from generation g reproduces an uninterrupted run exactly.

``resume=true`` takes ``checkpoint.pt`` in the job's own output dir first (when
``hydra.run.dir`` points at an old run), then the newest checkpoint under ``paths.outputs``
whose config matches this job's; ``resume=<path>`` names a checkpoint file or a run dir.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import signal
import tempfile
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

from torch_sfa.errors import ConfigError

FILENAME = "checkpoint.pt"
SIDECAR = "checkpoint.json"
VERSION = 2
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


def flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    """Nested mappings -> {"a.b.c": value} (for config diffs and config tables)."""
    if isinstance(node, Mapping):
        out: dict[str, Any] = {}
        for k, v in node.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: node}


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT/SIGTERM while a checkpoint is written (main thread only), so a signal
    arriving then is handled after the rename, not in the middle of it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _write_atomic(path: Path, write: Any) -> None:
    """``write(tmp)`` to a temporary file unique to this process, then rename it over
    ``path``: a kill never leaves half a file, and two writers never share a temp file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save(output_dir: Path, payload: dict[str, Any]) -> Path:
    """Write ``checkpoint.pt`` (with the RNG states) and its JSON sidecar atomically.

    Args:
        output_dir: the run dir.
        payload: tensors and plain values: ``config``, ``pipeline``, ``analysis``,
            ``rl`` (with ``rl["history"]["generation"]``).

    Returns:
        The path of ``checkpoint.pt``.
    """
    payload = {"version": VERSION, "rng": rng_state(), **payload}
    path = output_dir / FILENAME
    sidecar = {
        "version": VERSION,
        "config": payload["config"],
        "generation": int(payload["rl"]["history"]["generation"]),
    }
    with _signals_held():
        _write_atomic(path, lambda tmp: torch.save(payload, tmp))
        text = json.dumps(sidecar, indent=1) + "\n"
        _write_atomic(output_dir / SIDECAR, lambda tmp: Path(tmp).write_text(text))
    return path


def _bad(path: Path, why: str) -> ConfigError:
    return ConfigError(
        "resume",
        str(path),
        f"{why}; start afresh with resume=false, or give another checkpoint with resume=<path>",
    )


def load(path: Path) -> dict[str, Any]:
    """Load a checkpoint written by ``save`` onto the CPU (``weights_only=True``).

    RNG states stay CPU byte tensors (no map_location to the device here). A truncated,
    corrupt, empty or foreign file raises one ``ConfigError`` naming it.

    Args:
        path: the ``checkpoint.pt``.

    Returns:
        The checkpoint: ``version``, ``config``, ``pipeline``, ``analysis``, ``rl``,
        ``rng``.

    Raises:
        torch_sfa.errors.ConfigError: the file cannot be read as a checkpoint of this
            version (key ``resume``).
    """
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        why = (
            "cannot be read as a torch_sfa checkpoint: it holds Python objects besides tensors "
            "and plain values, which weights_only=True refuses unread"
        )
        raise _bad(path, why) from err
    except Exception as err:  # torch raises many kinds for a bad file; all mean the same here
        first = str(err).strip().splitlines()[0][:120] if str(err).strip() else ""
        why = "cannot be read as a torch_sfa checkpoint: truncated or not a torch file "
        raise _bad(path, why + f"({type(err).__name__}: {first})") from err
    if not isinstance(ckpt, Mapping) or ckpt.get("version") != VERSION:
        found = ckpt.get("version") if isinstance(ckpt, Mapping) else type(ckpt).__name__
        raise _bad(path, f"is not a version-{VERSION} torch_sfa checkpoint (found {found!r})")
    missing = {"config", "pipeline", "analysis", "rl", "rng"} - set(ckpt)
    if missing:
        raise _bad(path, f"lacks {', '.join(sorted(missing))}")
    return dict(ckpt)


def rng_state() -> dict[str, Any]:
    state = {"torch": torch.get_rng_state(), "python": random.getstate()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"].cpu())
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])


def config_diff(saved: Mapping, current: Mapping) -> list[str]:
    """Dotted keys whose values differ, ignoring ``IGNORED_KEYS`` (and their sub-keys)."""
    a, b = flatten(saved), flatten(current)

    def ignored(key: str) -> bool:
        return any(key == k or key.startswith(k + ".") for k in IGNORED_KEYS)

    return sorted(k for k in a.keys() | b.keys() if not ignored(k) and a.get(k) != b.get(k))


def _sidecar_config(path: Path) -> Mapping | None:
    """The config in a checkpoint's JSON sidecar, or None when it is missing or unreadable."""
    try:
        data = json.loads((path.parent / SIDECAR).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("version") != VERSION:
        return None
    config = data.get("config")
    return config if isinstance(config, Mapping) else None


def find(resume: bool | Path, config: Mapping, output_dir: Path, outputs_root: Path) -> Path | None:
    """The checkpoint to continue from, or None to start afresh (see the module docstring)."""
    if resume is False:
        return None
    if isinstance(resume, Path):
        path = resume / FILENAME if resume.is_dir() else resume
        if not path.is_file():
            raise ConfigError("resume", str(resume), "no checkpoint file there")
        return path
    own = output_dir / FILENAME
    if own.is_file():
        return own
    candidates = sorted(
        (p for p in outputs_root.rglob(SIDECAR) if p.parent != output_dir),
        key=lambda p: p.stat().st_mtime,
        reverse=True,
    )
    for sidecar in candidates:
        path = sidecar.parent / FILENAME
        saved = _sidecar_config(path)
        if saved is not None and path.is_file() and not config_diff(saved, config):
            return path
    return None


def check_compatible(ckpt: Mapping, config: Mapping, path: Path, episodes_per_gen: int) -> None:
    """Fail, naming the keys, when the checkpoint was written by a different experiment."""
    diff = config_diff(ckpt["config"], config)
    if diff:
        old, new = flatten(ckpt["config"]), flatten(config)
        shown = ", ".join(f"{k} (checkpoint {old.get(k)!r}, now {new.get(k)!r})" for k in diff[:5])
        raise ConfigError("resume", str(path), f"was written with a different config: {shown}")
    done = int(ckpt["rl"]["history"]["generation"]) * episodes_per_gen
    if done > int(config["rl"]["episodes"]):
        raise ConfigError(
            "rl.episodes", config["rl"]["episodes"], f"is below the {done} episodes already done"
        )
