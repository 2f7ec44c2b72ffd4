# @package _global_
# Issue 15, Pong easy 10x10 at the thesis budget (100 runs x 5000 episodes):
# the thesis stack (features=sfa), the policy on its 8 slowest features and their time
# differences (features.deltas, 16 inputs). The differences carry the ball's direction:
# best single |r| 0.71 dir_x and 0.81 dir_y, against 0.23 / 0.07 without (docs/results.md).
# Baseline: the same preset with features=driving_force (the true state and its
# differences: features.deltas applies to it too).
#   python train.py experiment=beyond_pong_easy
#   python train.py experiment=beyond_pong_easy features=driving_force
# Not run at this budget yet (docs/results.md, "Temporal features (issue 15)").
defaults:
  - override /task: pong
  - override /features: sfa
task:
  image_size: 10
  paddle_speed: 15.0
features:
  deltas: true
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
