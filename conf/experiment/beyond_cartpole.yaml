# @package _global_
# Issue 15, cart-pole 50x10 at the thesis budget (100 runs x 5000 episodes): the thesis stack
# with frame differences before the first SFA (features=temporal_sfa), the policy on its 8
# slowest features and their time differences (features.deltas).  Baseline: the same preset
# with features=driving_force (the policy on the true state and its differences).
#   python train.py experiment=beyond_cartpole
#   python train.py experiment=beyond_cartpole features=driving_force
# Not yet run at this budget (docs/results.md, "Temporal features (issue 15)").
defaults:
  - override /task: cartpole
  - override /features: temporal_sfa
task:
  width: 50
  height: 10
features:
  deltas: true
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
