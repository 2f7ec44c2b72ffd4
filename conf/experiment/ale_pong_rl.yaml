# @package _global_
# Issue 14, FEM on real Atari Pong (task=ale_pong: 40x40 frames of the playfield, fitness
# = the score in the first 500 agent steps of a game): the thesis stack with the policy on
# its 16 slowest features (features=sfa_k16; why 16, not 8: docs/results.md), 3 runs x 1500
# episodes (150 generations of pop 10), and the samples of a search in one generation play
# from the same start with the same sticky-action draws (rl.common_starts: ALE's envs of a
# start group get one seed).
# Baselines: the same preset with features=driving_force (the RAM state) or features=pca.
#   python train.py experiment=ale_pong_rl
#   python train.py experiment=ale_pong_rl features=driving_force
# Measured in docs/results.md, "Atari Pong from its pixels" (session 18).
defaults:
  - override /task: ale_pong
  - override /features: sfa_k16
rl:
  runs: 3
  episodes: 1500
  common_starts: true
