"""Entry point: ``python train.py task=pong`` (see conf/config.yaml and the README).

The decorator composes the config from conf/ (typed by the schemas that importing
``torch_sfa.experiment`` registers) and the command line; everything else is
``torch_sfa.experiment.run``, a plain function of that config.
"""

import hydra
from omegaconf import DictConfig

from torch_sfa.experiment import run
from torch_sfa.experiment.run_dir import Preempted


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    """Run one job; return its final reward (what a Hydra sweeper would optimize).

    SIGTERM (a preemption) ends the job with exit status 128 + 15 after its checkpoint.
    """
    try:
        return run(cfg).get("final_reward", float("nan"))
    except Preempted as stop:
        raise SystemExit(128 + stop.signum) from None


if __name__ == "__main__":
    main()
