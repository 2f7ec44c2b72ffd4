# @package _global_
# Issue 15, Pong hard 10x10 (paddle speed 5) at the thesis budget (100 runs x 5000 episodes):
# the thesis stack (features=sfa), the policy on its 8 slowest features and the 4 slowest
# features of the time differences of all 32 outputs (features.velocities, 12 inputs;
# torch_sfa.DifferenceSFA). Of the two temporal inputs measured at this budget it is the
# better one (features.deltas=true for the other); docs/results.md, "Temporal features
# (issue 15)", has both and the driving force.
# Baseline: the same preset with features=driving_force (the true state, and the slow
# features of its differences: features.velocities applies to it too).
#   python train.py experiment=beyond_pong_hard
#   python train.py experiment=beyond_pong_hard features=driving_force
defaults:
  - override /task: pong_hard
  - override /features: sfa
task:
  image_size: 10
  paddle_speed: 5.0
features:
  velocities: 4
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
