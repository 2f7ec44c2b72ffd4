"""The learning system of the thesis (figure 3.1) as a plain function of a config.

``run(cfg)`` is what ``train.py`` calls: SFA phase (random-walk data, fitting, slowness and
correlation analysis), RL phase (batched FEM searches over a LinearPolicy), and the outputs
(TensorBoard events, metrics.json, checkpoint.pt, PNG figures) in the job's output dir.
"""

from torch_sfa.experiment.runner import run

__all__ = ["run"]
