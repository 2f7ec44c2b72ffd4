"""One run per run dir, and preemption signals that end in a checkpoint.

``locked(output_dir)`` holds an exclusive ``flock`` on ``run.lock`` for the whole run: a
second run started in the same dir (Hydra's default dir has one-second resolution; a user
may point two jobs at one dir) is refused at once with a clear error, instead of both
writing the same files. The lock dies with its process, so a killed run leaves no stale lock.

``on_signals()`` turns SIGTERM (what Slurm and most schedulers send on preemption) into a
``Preempted`` exception, a ``KeyboardInterrupt``, so it takes the same path as Ctrl-C: the
RL phase writes a checkpoint of the last finished generation before the job ends.
"""

from __future__ import annotations

import fcntl
import os
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from torch_sfa.errors import ConfigError

LOCKFILE = "run.lock"


class Preempted(KeyboardInterrupt):
    """A termination signal (SIGTERM) received during the run."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"received {signal.Signals(signum).name}")


@contextmanager
def locked(output_dir: Path) -> Iterator[None]:
    """Hold the run dir's lock; refuse with a ConfigError when another process holds it."""
    output_dir.mkdir(parents=True, exist_ok=True)
    path = output_dir / LOCKFILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = path.read_text().strip() or "another process"
            raise ConfigError(
                "hydra.run.dir",
                str(output_dir),
                f"is in use by a running job ({holder}); give each run its own dir "
                "(hydra.run.dir=... or paths.output_dir=...)",
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode())
        yield
    finally:
        os.close(fd)  # releases the lock


@contextmanager
def on_signals() -> Iterator[None]:
    """Raise ``Preempted`` on SIGTERM while inside (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Preempted(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
