# @package _global_
# Issue 15, Pong easy 10x10 at the thesis budget (100 runs x 5000 episodes): the thesis
# stack with the policy on its 6 slowest features (features=sfa_k6, 7 parameters against
# the driving force's 6). The FEM settings are the thesis preset's, the same for both.
# Baseline: the same preset with features=driving_force (the true state, 5 inputs).
#   python train.py experiment=beyond_pong_easy
#   python train.py experiment=beyond_pong_easy features=driving_force
# Measured in docs/results.md, "What the gap to the driving force is made of".
defaults:
  - override /task: pong
  - override /features: sfa_k6
task:
  image_size: 10
  paddle_speed: 15.0
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
