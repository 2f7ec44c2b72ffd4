# Pong_hard (thesis section 3.4.2): Pong with the paddle at 5% of the height per step.
# `task=pong_hard` is `task=pong task.paddle_speed=5` with the SFA phase's random walk of
# torch_sfa.envs.RandomWalk's defaults (an Ornstein-Uhlenbeck force, rate 0.3 / noise 0.3 /
# retarget 0.05) instead of the easy task's constant-speed walk.  With the slow paddle, FEM
# on the slow features learns more from this walk's features: last-500 3.26 / 3.22 against
# 1.85 / 1.98 (seeds 0 / 1, 20 runs x 3000 episodes, 10x10; docs/results.md, section 3).
defaults:
  - pong
  - _self_
paddle_speed: 5.0
walk:
  rate: 0.3
  noise: 0.3
  retarget_prob: 0.05
  aim_prob: 0.0      # measured without aiming (docs/results.md, Pong hard)
