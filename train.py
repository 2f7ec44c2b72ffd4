"""Entry point: ``python train.py task=pong`` (see conf/config.yaml and the README).

The decorator composes the config from conf/ (typed by the schemas that importing
``torch_sfa.experiment`` registers) and the command line; everything else is
``torch_sfa.experiment.run``, a plain function of that config.
"""

import hydra
from omegaconf import DictConfig

from torch_sfa.experiment import run


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    """Run one job; return its final reward (what a Hydra sweeper would optimize)."""
    return run(cfg).get("final_reward", float("nan"))


if __name__ == "__main__":
    main()
