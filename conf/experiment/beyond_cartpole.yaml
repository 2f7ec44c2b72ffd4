# @package _global_
# Issue 15, cart-pole 50x10 at the thesis budget (100 runs x 5000 episodes): the thesis
# stack (features=sfa), the policy on all 32 slow features and their time differences
# (features.deltas with k: all, 64 inputs). A linear readout of those gives the pole's
# angular velocity at r 0.92; of the 8 slowest and their differences, 0.12 (docs/results.md).
# Baseline: the same preset with features=driving_force (the true state and its
# differences: features.deltas applies to it too).
#   python train.py experiment=beyond_cartpole
#   python train.py experiment=beyond_cartpole features=driving_force
# Not run at this budget yet (docs/results.md, "Temporal features (issue 15)").
defaults:
  - override /task: cartpole
  - override /features: sfa
task:
  width: 50
  height: 10
features:
  k: all
  deltas: true
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
