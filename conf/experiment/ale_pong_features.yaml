# @package _global_
# Issue 14, slow features of real Atari Pong that follow the ball and the paddle at once
# (session 23): the SFA-phase walk goes for every ball (task.walk.aim_prob=1) but just in
# time (task.walk.aim_lead=2: from 2 steps before the paddle must move), so rallies fill the
# data while the paddle wanders on its own for most of each approach; linear slow features
# (features=sfa_linear) whose 16 slowest outputs are rotated among themselves by their
# lagged covariances (features.stack.top_lags / top_lag_outputs), the policy on the 8
# slowest. A token RL phase: the features are what this preset is for; add rl.runs /
# rl.episodes (or experiment=ale_pong_rl's settings) for a search.
#   python train.py experiment=ale_pong_features
#   python benchmarks/results_ale_pong.py --sweep-dir <the run's dir>   # the in-play columns
# Measured in docs/results.md, "Atari Pong from its pixels" (session 23).
defaults:
  - override /task: ale_pong
  - override /features: sfa_linear
task:
  walk:
    aim_prob: 1.0
    aim_lead: 2.0
features:
  stack:
    top_lags: [5, 10, 20]
    top_lag_outputs: 16
rl:
  runs: 1
  episodes: 10
