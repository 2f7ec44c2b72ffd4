"""benchmarks/results_temporal.py runs train.py per variant and re-measures the runs with
the episode starts handed to the temporal layers."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_results_temporal_prints_both_tables(tmp_path):
    cmd = [sys.executable, "benchmarks/results_temporal.py", "--task", "pong"]
    cmd += ["--variants", "sfa,deltas", "--exact", "--out", str(tmp_path)]
    cmd += ["experiment=smoke", "task.image_size=5", "features.stack.layers=2"]
    cmd += ["features.stack.out_features=8", "features.k=4"]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    lines = [line for line in out.splitlines() if line.startswith("| ")]
    assert lines[0].startswith("| variant | \\|r\\| ball_x")
    sfa, deltas = lines[1], lines[2]  # the train.py table: variant, |r| ..., outputs, fit s
    assert sfa.startswith("| sfa |") and sfa.split(" | ")[-2] == "8"
    assert deltas.startswith("| deltas |") and deltas.split(" | ")[-2] == "8"  # 4 + 4
    exact = [line for line in lines if " / " in line]
    assert len(exact) == 2 and exact[1].startswith("| deltas |")
    assert (tmp_path / "pong_deltas_seed0" / "metrics.json").exists()
