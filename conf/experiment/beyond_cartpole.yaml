# @package _global_
# Issue 15, cart-pole 50x10 at the thesis budget (100 runs x 5000 episodes): the SFA-phase
# walk holds the pole in every episode (task.walk.aim_prob=1, torch_sfa.envs.BalancingWalk),
# and the policy sees the 16 slowest features of the thesis stack and their time
# differences (features=sfa_k16_lags with features.deltas: 32 inputs). Under the plain walk
# the pole falls within a dozen steps, and no image method learns (docs/results.md, section
# 5). The stack's last SFA breaks ties by lagged covariances (features.stack.top_lags): the
# pole's angle is otherwise spread over several equally slow outputs, and the difference of
# its feature is then a poor angular velocity.
# Each sampled policy is judged on the mean of 2 episodes (rl.episodes_per_sample), and the
# samples of a search in one generation play from the same 2 starts (rl.common_starts): the
# fitness of one episode depends much on its start, and the 33-parameter search drifts on
# that noise.
# Baseline: the same preset with features=driving_force (the true state and its
# differences, standardized on the same walk: features.deltas applies to it too).
#   python train.py experiment=beyond_cartpole
#   python train.py experiment=beyond_cartpole features=driving_force
# Measured at 20 x 2000 (section 5's budget) and at this one: docs/results.md, "Cart-pole
# from pixels: a walk that holds the pole".
defaults:
  - override /task: cartpole
  - override /features: sfa_k16_lags
task:
  width: 50
  height: 10
  walk:
    aim_prob: 1.0
features:
  deltas: true
rl:
  runs: 100
  episodes: 5000
  episodes_per_sample: 2
  common_starts: true
  checkpoint_every: 20
