# @package _global_
# Issue 15, Pong hard 10x10 (paddle speed 5) at the thesis budget (100 runs x 5000 episodes): the thesis stack
# with frame differences before the first SFA (features=temporal_sfa), the policy on its 8
# slowest features and their time differences (features.deltas).  Baseline: the same preset
# with features=driving_force (the policy on the true state and its differences).
#   python train.py experiment=beyond_pong_hard
#   python train.py experiment=beyond_pong_hard features=driving_force
# Not yet run at this budget (docs/results.md, "Temporal features (issue 15)").
defaults:
  - override /task: pong_hard
  - override /features: temporal_sfa
task:
  image_size: 10
  paddle_speed: 5.0
features:
  deltas: true
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
