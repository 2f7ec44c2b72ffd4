# The driving force plus Gaussian noise during RL (figure 4.10: "noise for generalization").
# The noise std is in units of each standardized component's std.
defaults:
  - driving_force
  - _self_
name: driving_force_noise
rl_noise_std: 0.05
