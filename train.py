"""Entry point: ``python train.py task=pong`` (see conf/config.yaml and the README).

The decorator composes the config from conf/ (typed by the schemas that importing
``torch_sfa.experiment`` registers) and the command line; everything else is
``torch_sfa.experiment.run``, a plain function of that config.
"""

import os

# PyTorch's CPU allocator puts tensors of 2 MB and more on transparent huge pages when
# this is set (it reads it once, at its first large allocation, hence before any import):
# a streamed fit allocates many large chunk-sized tensors per pass, and their 4 KB page
# faults dominated a streamed 200x200 SFA phase (docs/results.md).
os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from torch_sfa.experiment import run  # noqa: E402
from torch_sfa.experiment.run_dir import Preempted  # noqa: E402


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
