# @package _global_
# Feature extractors compared in figure 4.9 (add task=cartpole for figure 4.15).
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      features: sfa,pca,pca_ica,driving_force
