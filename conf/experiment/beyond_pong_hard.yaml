# @package _global_
# Issue 15, Pong hard (paddle speed 5) at the thesis budget (100 runs x 5000 episodes): the
# thesis stack (features=sfa) on 20x20 frames, the policy on its 8 slowest features and the
# 4 slowest features of the time differences of all 32 outputs (features.velocities, 12
# inputs; torch_sfa.DifferenceSFA), their ties broken by lagged covariances
# (features.velocity_lags). A slow paddle must lead the ball, so the policy needs the ball's
# velocity. docs/results.md ("Temporal features", its session 22 part) measures that the
# positions and their exact one-step differences are enough, and that what limits the slow
# features is how precisely their differences carry the velocity.
# - The SFA-phase walk aims at half of the approaches (task.walk.aim_prob=0.5): rallies
#   bring the ball's returns, and so both signs of its x velocity, into the data.
# - 20x20 frames carry the ball's one-step displacement more precisely than 10x10.
# - Each sampled policy is judged on the mean of 2 episodes (rl.episodes_per_sample) from
#   starts common to a search's samples in one generation (rl.common_starts).
# Baseline: the same preset with features=driving_force (the true state, and the slow
# features of its differences: features.velocities and velocity_lags apply to it too).
#   python train.py experiment=beyond_pong_hard
#   python train.py experiment=beyond_pong_hard features=driving_force
defaults:
  - override /task: pong_hard
  - override /features: sfa
task:
  image_size: 20
  paddle_speed: 5.0
  walk:
    aim_prob: 0.5
features:
  velocities: 4
  velocity_lags: [5, 10, 20]
rl:
  runs: 100
  episodes: 5000
  episodes_per_sample: 2
  common_starts: true
  checkpoint_every: 20
