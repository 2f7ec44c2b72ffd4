"""The thesis's published numbers, in one place for the results scripts and the tests.

Source: the thesis text (``../shared/thesis.txt`` beside the repository): tables 4.1-4.4
(correlation coefficients of the best SFA output with each driving-force component, and the
"Slow Feature Nr" column), section 4.1 (features slower than the slowest non-constant input
pixel; the eta order of the driving force), the figure numbers of the eta plots (4.1-4.7,
4.11-4.14) and the RL budget of figure 4.9. Values are copied as printed (4 decimals; the
feature numbers are strings because the cart-pole ones are ranges). Nothing here is measured
by this repository: our numbers are in docs/results.md.
"""

from __future__ import annotations

from typing import Final

#: Tables 4.1-4.4: {(task, time_frame): {component: {image size: |corr|}}}. Pong sizes are
#: the square's side, cart-pole sizes "WxH".
CORRELATION: Final[dict[tuple[str, bool], dict[str, dict[int | str, float]]]] = {
    ("pong", False): {  # table 4.1
        "ball_x": {5: 0.8664, 10: 0.8823, 20: 0.8878, 50: 0.8933},
        "ball_y": {5: 0.8884, 10: 0.9154, 20: 0.9347, 50: 0.9340},
        "dir_x": {5: 0.2572, 10: 0.2405, 20: 0.2233, 50: 0.2204},
        "dir_y": {5: 0.1675, 10: 0.1298, 20: 0.1075, 50: 0.1053},
        "paddle_y": {5: 0.9072, 10: 0.9241, 20: 0.9309, 50: 0.9329},
    },
    ("pong", True): {  # table 4.2
        "ball_x": {5: 0.9096, 10: 0.8601, 20: 0.7590},
        "ball_y": {5: 0.9423, 10: 0.8963, 20: 0.7903},
        "dir_x": {5: 0.1697, 10: 0.2839, 20: 0.2882},
        "dir_y": {5: 0.2068, 10: 0.2855, 20: 0.3031},
        "paddle_y": {5: 0.962, 10: 0.9595, 20: 0.9492},
    },
    ("cartpole", False): {  # table 4.3
        "theta": {"30x6": 0.5315, "40x8": 0.4747, "50x10": 0.3200, "100x20": 0.4312},
        "omega": {"30x6": 0.4050, "40x8": 0.3711, "50x10": 0.2612, "100x20": 0.3469},
        "x": {"30x6": 0.5093, "40x8": 0.4952, "50x10": 0.5112, "100x20": 0.3925},
        "v": {"30x6": 0.2785, "40x8": 0.2649, "50x10": 0.1961, "100x20": 0.2581},
    },
    ("cartpole", True): {  # table 4.4
        "theta": {"30x6": 0.6014, "40x8": 0.5079, "50x10": 0.5305},
        "omega": {"30x6": 0.4565, "40x8": 0.3881, "50x10": 0.4141},
        "x": {"30x6": 0.4707, "40x8": 0.5279, "50x10": 0.4185},
        "v": {"30x6": 0.3172, "40x8": 0.2707, "50x10": 0.3039},
    },
}

#: The number of each table: {(task, time_frame): "4.n"}.
TABLE: Final[dict[tuple[str, bool], str]] = {
    ("pong", False): "4.1",
    ("pong", True): "4.2",
    ("cartpole", False): "4.3",
    ("cartpole", True): "4.4",
}

#: The tables' "Slow Feature Nr" column: the best output's slowness rank (0 = slowest).
FEATURE_NR: Final[dict[tuple[str, bool], dict[str, str]]] = {
    ("pong", False): {"ball_x": "2", "ball_y": "0", "dir_x": "2", "dir_y": "18", "paddle_y": "1"},
    ("pong", True): {"ball_x": "2", "ball_y": "1", "dir_x": "9", "dir_y": "13", "paddle_y": "0"},
    ("cartpole", False): {"theta": "28-50", "omega": "28-50", "x": "11-27", "v": "7-41"},
    ("cartpole", True): {"theta": "25-34", "omega": "25-34", "x": "4-22", "v": "25-34"},
}

#: Section 4.1, Pong without time frame: output features slower than the slowest
#: non-constant input pixel, per image size.
SLOWER_THAN_INPUTS: Final[dict[int, str]] = {5: "8-9", 10: "8-9", 20: "8-9", 50: "29"}

#: Section 4.1: the driving force of Pong from the slowest to the fastest component.
PONG_ETA_ORDER: Final[tuple[str, ...]] = ("ball_y", "paddle_y", "ball_x", "dir_y", "dir_x")

#: The eta plots: {(task, time_frame): {image size: figure number}}; 4.8 is the pixel heat map.
ETA_FIGURE: Final[dict[tuple[str, bool], dict[int | str, str]]] = {
    ("pong", False): {5: "4.1", 10: "4.2", 20: "4.3", 50: "4.4"},
    ("pong", True): {5: "4.5", 10: "4.6", 20: "4.7"},
    ("cartpole", False): {"30x6": "4.11", "40x8": "4.12", "50x10": "4.13", "100x20": "4.14"},
}
HEATMAP_FIGURE: Final[str] = "4.8"

#: Figure 4.9: "averaged reward during the training phase over 100 runs, with each
#: consisting of 5000 episodes" (conf/experiment/thesis.yaml).
FIG4_9_RUNS: Final[int] = 100
FIG4_9_EPISODES: Final[int] = 5000


def sizes(task: str, time_frame: bool = False) -> list[int | str]:
    """The image sizes of the thesis's table for ``task`` (pong: sides, cart-pole: "WxH")."""
    return list(next(iter(CORRELATION[(task, time_frame)].values())))
