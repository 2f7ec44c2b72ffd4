"""The learning system from Python: compose train.py's config, run it, stop it, resume it.

`train.py task=pong` is `torch_sfa.experiment.run(cfg)` on the config Hydra composes from
conf/ and the command line. Hydra's compose API gives the same config in a script or a
notebook; `paths.output_dir` says where the run writes (train.py lets Hydra choose).

    python examples/train_from_python.py --out /tmp/run     # a smoke-sized run, seconds
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import open_dict

from torch_sfa.experiment import run

CONF = Path(__file__).resolve().parents[1] / "conf"


# --8<-- [start:core]
def config(out: Path, *overrides: str):
    """The config `python train.py <overrides>` would run, writing into ``out``."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides))
    with open_dict(cfg):
        cfg.paths.output_dir = str(out)
        cfg.paths.outputs = str(out.parent)
    return cfg


# --8<-- [end:core]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="run dir (default: a temporary one)")
    parser.add_argument("overrides", nargs="*", default=[], help="more train.py overrides")
    args = parser.parse_args(argv)
    out = Path(args.out or tempfile.mkdtemp(prefix="torch_sfa_run_")) / "job"

    # --8<-- [start:run]
    # experiment=smoke: a tiny budget; the stack shrunk to 2 layers of 16 features
    small = [
        "experiment=smoke",
        "task.image_size=5",
        "features.stack.layers=2",
        "features.stack.out_features=16",
        "logging.figures=false",
        *args.overrides,
    ]

    # 1. stop after 3 episodes per run (as if preempted): the checkpoint is written first
    first = run(config(out, *small, "rl.stop_after_episodes=3"))
    print("first call:", {k: first[k] for k in ("interrupted",) if k in first})

    # 2. resume=true finds the newest run whose config matches and continues it
    metrics = run(config(out, *small, "resume=true"))
    print("final reward:", metrics["final_reward"])
    print("files:", sorted(p.name for p in out.iterdir()))
    # --8<-- [end:run]
    saved = json.loads((out / "metrics.json").read_text())
    return {"first": first, "metrics": metrics, "saved": saved, "out": out}


if __name__ == "__main__":
    main()
