# Pong_hard (thesis section 3.4.2): Pong with the paddle at 5% of the height per step.
# `task=pong_hard` is `task=pong task.paddle_speed=5` with the SFA phase's random walk of
# torch_sfa.envs.RandomWalk's defaults (an Ornstein-Uhlenbeck force, rate 0.3 / noise 0.3 /
# retarget 0.05) instead of the easy task's constant-speed walk: with the slow paddle, FEM
# on the slow features learns more from this walk's features (docs/results.md, Pong hard).
defaults:
  - pong
  - _self_
paddle_speed: 5.0
walk:
  rate: 0.3
  noise: 0.3
  retarget_prob: 0.05
  aim_prob: 0.0      # measured without aiming (docs/results.md, Pong hard)
