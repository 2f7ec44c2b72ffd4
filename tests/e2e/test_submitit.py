"""The Slurm route, run for real on this machine: a sweep through Hydra's submitit launcher
in its local mode (``hydra/launcher=submitit_local``: the same plugin, job pickling and job
dirs as ``submitit_slurm``, with processes instead of cluster jobs)."""

from __future__ import annotations

import json

import pytest

from .conftest import TINY
from .test_cli import _jobs, _train

pytest.importorskip(
    "hydra_plugins.hydra_submitit_launcher",
    reason="the slurm extra (hydra-submitit-launcher) is not installed",
)


def test_sweep_through_the_submitit_launcher(tmp_path):
    cwd, sweep = tmp_path / "cwd", tmp_path / "sweep"
    cwd.mkdir()
    launcher = ["hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10"]
    proc = _train(["-m", *TINY, "seed=0,1", f"hydra.sweep.dir={sweep}", *launcher], cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    jobs = _jobs(sweep)
    assert [j.name.split("_", 1)[0] for j in jobs] == ["0", "1"], list(sweep.rglob("*"))[:50]
    rewards = []
    for job in jobs:
        metrics = json.loads((job / "metrics.json").read_text())
        assert metrics["episodes"] == 6 and (job / "checkpoint.pt").is_file()
        rewards.append(metrics["reward_curve"])
    assert (sweep / ".submitit").is_dir()  # submitit's own logs: the jobs went through it
    assert rewards[0] != rewards[1]  # two seeds, two runs
