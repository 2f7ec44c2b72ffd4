"""benchmarks/bench_hsfa.py runs end to end at tiny sizes (no MDP unless its venv exists)."""

import importlib.util
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
MDP_PYTHON = Path("/tmp/mdp-venv/bin/python")


def _bench():
    spec = importlib.util.spec_from_file_location(
        "bench_hsfa", ROOT / "benchmarks" / "bench_hsfa.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_hsfa"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_bench_hsfa_prints_its_tables(capsys, threads):
    args = ["--sizes", "20", "--fit-frames", "200", "--batch", "150", "--repeats", "1"]
    args += ["--threads", "1", "--compare-size", "20", "--envs", "4", "--steps", "200"]
    _bench().main([*args, "--test-steps", "50"])
    out = capsys.readouterr().out
    assert "| 20x20 | 1 | 150 x 400 |" in out and "| 20x20 | 1 | 100 x 400 (rollout) |" in out
    assert "grid 20 -> 3" in out and "| fit s |" in out
    assert out.count("best abs corr") == 3
    assert "| Pong | torch_sfa | torch_sfa, top lags [10, 20, 40] among 8 |" in out
    fit_row = next(line for line in out.splitlines() if line.startswith("| fit s |"))
    assert len(fit_row.split("|")) == 5  # a value for each network


@pytest.mark.skipif(not MDP_PYTHON.exists(), reason="no MDP 3.6 venv at /tmp/mdp-venv")
def test_mdp_switchboard_cuts_our_fields():
    assert _bench().switchboard_check(str(MDP_PYTHON)).startswith("same 6 fields of 30 values")


@pytest.mark.skipif(not MDP_PYTHON.exists(), reason="no MDP 3.6 venv at /tmp/mdp-venv")
def test_levels_compare_our_float64_network_with_mdps(capsys, threads):
    """--levels: our pooled network is MDP's algorithm, so its first SFA (a linear SFA on
    the same pooled fields of the same frames) has MDP's delta values."""
    args = ["--sizes", "", "--threads", "1", "--compare-size", "20", "--envs", "4"]
    args += ["--steps", "200", "--test-steps", "50", "--levels", "--mdp-python", str(MDP_PYTHON)]
    _bench().main(args)
    out = capsys.readouterr().out
    level = next(line for line in out.splitlines() if line.startswith("| 1: 20x20x1 -> 3x3x16 |"))
    reduce_gap = float(level.split("|")[5].split(",")[0])
    assert reduce_gap < 1e-4
    assert "| top |" in out and "ours float64 |" in out and "MDP |" in out


def test_levels_without_mdp_is_refused(capsys):
    with pytest.raises(SystemExit):
        _bench().main(["--sizes", "", "--levels"])
    assert "--levels compares with MDP" in capsys.readouterr().err
