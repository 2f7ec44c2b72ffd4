# @package _global_
# Near-optimal Pong play on slow features (docs/results.md, "Beyond the thesis"): 16 slow
# features, each sampled policy judged on the mean of 8 episodes, and an RMS-std floor so
# the 17-parameter search does not collapse early.  20 runs x 40000 episodes: 500
# generations of 10 samples x 8 episodes, played side by side in one batch of 1600 envs.
# Restarts: a search whose mean fitness over its last 50 samples is still below 8 (of 10)
# after 150 generations begins again (torch_sfa.optim.fem): a stuck search sits at the
# min_std floor like a converged one, only its level tells them apart.
# Its results on Pong easy 10x10 are in docs/results.md ("Beyond the thesis").
#   python train.py task=pong experiment=near_optimal
features:
  k: 16
optimizer:
  min_std: 0.05
  restart_below: 8.0
  restart_after: 1500   # samples: 150 generations of popsize 10
rl:
  runs: 20
  episodes: 40000
  episodes_per_sample: 8
  checkpoint_every: 20
