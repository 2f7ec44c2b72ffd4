# PCA followed by FastICA on the image data (figure 4.9).  ICA components have no natural
# order, so the policy gets the k slowest of them, standardized.
defaults:
  - features_schema
  - /stack/pca_ica_stack_schema@stack
  - _self_
name: pca_ica
source: frames
k: 8
select: slowest
standardize: true
rl_noise_std: 0.0
stack:
  _target_: torch_sfa.stacks.pca_ica_stack
  out_features: 32
