# @package _global_
# RL on the driving force with and without noise, and on SFA of the driving force (figure 4.10).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      features: driving_force,driving_force_noise,sfa_driving_force
