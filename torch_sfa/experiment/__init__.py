"""The learning system of the thesis (figure 3.1), as typed phases behind one entry point.

``run(cfg)`` is what ``train.py`` calls: ``build(cfg)`` turns the Hydra config into an
``Experiment`` of typed objects, and ``run_experiment`` runs the SFA phase (random-walk data,
fitting, slowness and correlation analysis), the RL phase (batched FEM searches over a
LinearPolicy) and writes the outputs (TensorBoard events, metrics.json, checkpoint.pt, PNG
figures) in the job's output dir. Importing this package registers the config schemas in
Hydra's ConfigStore.
"""

from torch_sfa.experiment.build import build
from torch_sfa.experiment.runner import run, run_experiment
from torch_sfa.experiment.schema import register_configs
from torch_sfa.experiment.spec import Experiment

register_configs()

__all__ = ["Experiment", "build", "register_configs", "run", "run_experiment"]
