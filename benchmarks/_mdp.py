"""Running MDP 3.6 beside torch_sfa: a script in another interpreter (MDP 3.6 needs
numpy < 1.24, hence its own venv; MDP is never a dependency of the package), with the
arrays it reads and writes passed as ``.npy`` files in a temporary folder."""

from __future__ import annotations

import os
import subprocess
import tempfile
from collections.abc import Sequence

import numpy as np
import torch


def run_mdp(
    python: str,
    script: str,
    inputs: dict[str, np.ndarray],
    args: Sequence[object] = (),
    outputs: Sequence[str] = (),
) -> tuple[str, dict[str, np.ndarray]]:
    """Run ``python -c script FOLDER *args`` where FOLDER holds ``<name>.npy`` for each of
    ``inputs``, with as many OpenMP threads as torch uses; return its stdout and the arrays
    ``<name>.npy`` of ``outputs`` it wrote into FOLDER."""
    with tempfile.TemporaryDirectory() as tmp:
        for name, array in inputs.items():
            np.save(os.path.join(tmp, f"{name}.npy"), array)
        out = subprocess.run(
            [python, "-c", script, tmp, *map(str, args)],
            capture_output=True,
            text=True,
            env={**os.environ, "OMP_NUM_THREADS": str(torch.get_num_threads())},
        )
        if out.returncode != 0:
            raise RuntimeError(f"the MDP run failed:\n{out.stderr[-2000:]}")
        return out.stdout, {name: np.load(os.path.join(tmp, f"{name}.npy")) for name in outputs}
