"""train.py as users run it: a multirun of two tiny jobs, the joblib launcher, errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import ROOT, TINY

TRAIN = str(ROOT / "train.py")


def _train(args: list[str], cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, TRAIN, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _jobs(sweep: Path) -> list[Path]:
    return sorted(p.parent for p in sweep.glob("*/metrics.json"))


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_multirun_writes_every_job_dir(tmp_path, launcher):
    cwd, sweep = tmp_path / "cwd", tmp_path / "sweep"
    cwd.mkdir()
    extra = ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"] if launcher == "joblib" else []
    proc = _train(["-m", *TINY, "seed=0,1", f"hydra.sweep.dir={sweep}", *extra], cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    jobs = _jobs(sweep)
    assert len(jobs) == 2, list(sweep.iterdir())
    for job in jobs:
        assert (job / "checkpoint.pt").is_file() and list(job.glob("events.out.tfevents.*"))
        assert (job / ".hydra" / "config.yaml").is_file()
    overrides = [(j / ".hydra" / "overrides.yaml").read_text() for j in jobs]
    assert "seed=0" in overrides[0] and "seed=1" in overrides[1]
    assert [j.name.split("_", 1)[0] for j in jobs] == ["0", "1"]
    assert list(cwd.iterdir()) == []  # nothing written to the current directory
    if launcher == "joblib":  # 2 parallel jobs share the cores
        threads = json.loads((jobs[0] / "metrics.json").read_text())["torch_threads"]
        assert threads == max(1, (os.cpu_count() or 1) // 2)


def test_single_run_writes_only_under_outputs(tmp_path):
    proc = _train([*TINY], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert [p.name for p in tmp_path.iterdir()] == ["outputs"]
    (job,) = (tmp_path / "outputs" / "runs").iterdir()
    assert (job / "metrics.json").is_file()
    assert "final" in proc.stdout  # the summary


def test_unknown_features_option_is_reported(tmp_path):
    proc = _train(["features=nope"], tmp_path)
    assert proc.returncode != 0
    assert "features/nope" in proc.stderr and "driving_force" in proc.stderr, proc.stderr


def test_bad_value_fails_fast_naming_the_key(tmp_path):
    proc = _train(["task.image_size=0"], tmp_path)
    assert proc.returncode != 0
    assert "task.image_size=0" in proc.stderr, proc.stderr[-2000:]
    assert not list(tmp_path.rglob("checkpoint.pt"))
