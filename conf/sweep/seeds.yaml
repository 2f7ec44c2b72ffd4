# @package _global_
# Repeat the current configuration with five seeds.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: 0,1,2,3,4
