# @package _global_
# Issue 15, Pong hard 10x10 (paddle speed 5) at the thesis budget (100 runs x 5000 episodes):
# the thesis stack (features=sfa), the policy on its 8 slowest features and their time
# differences (features.deltas, 16 inputs). The differences carry the ball's direction (measured on Pong easy):
# best single |r| 0.71 dir_x and 0.81 dir_y, against 0.23 / 0.07 without (docs/results.md).
# Baseline: the same preset with features=driving_force (the true state and its
# differences: features.deltas applies to it too).
#   python train.py experiment=beyond_pong_hard
#   python train.py experiment=beyond_pong_hard features=driving_force
# Not run at this budget yet (docs/results.md, "Temporal features (issue 15)").
defaults:
  - override /task: pong_hard
  - override /features: sfa
task:
  image_size: 10
  paddle_speed: 5.0
features:
  deltas: true
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
