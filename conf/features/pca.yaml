# PCA on the image data (figure 4.9): the policy gets the first k principal components
# (largest variance first, PCA's own ranking), standardized.
defaults:
  - features_schema
  - /stack/pca_stack_schema@stack
  - _self_
name: pca
source: frames
k: 8
select: first
standardize: true
rl_noise_std: 0.0
stack:
  _target_: torch_sfa.stacks.pca_stack
  out_features: 32
