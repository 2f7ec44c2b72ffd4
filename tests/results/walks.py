"""The SFA-phase walk of conf/task/pong.yaml, built the way train.py builds it."""

from pathlib import Path

from omegaconf import OmegaConf

from torch_sfa.experiment.sfa_phase import make_walk

PONG_TASK = Path(__file__).resolve().parents[2] / "conf" / "task" / "pong.yaml"


def pong_walk(seed: int):
    """``make_walk`` on ``task=pong``'s walk settings (the AimedWalk of the defaults)."""
    return make_walk(OmegaConf.load(PONG_TASK), seed)
