# @package _global_
# Issue 14, FEM on real Atari Pong (task=ale_pong: 40x40 frames of the playfield, fitness
# = the score in the first 500 agent steps of a game): the policy on the 8 slowest linear
# slow features (features=sfa_linear: the thesis stack's first layer alone; why linear:
# docs/results.md), 3 runs x 1500 episodes (150 generations of pop 10), and the samples of
# a search in one generation play from the same start with the same sticky-action draws
# (rl.common_starts: ALE's envs of a start group get one seed).
# Baselines: the same preset with features=driving_force (the RAM state) or features=pca;
# features=sfa_k16 is the thesis stack (session 18).
#   python train.py experiment=ale_pong_rl
#   python train.py experiment=ale_pong_rl features=driving_force
# Measured in docs/results.md, "Atari Pong from its pixels" (sessions 18 and 19).
defaults:
  - override /task: ale_pong
  - override /features: sfa_linear
rl:
  runs: 3
  episodes: 1500
  common_starts: true
