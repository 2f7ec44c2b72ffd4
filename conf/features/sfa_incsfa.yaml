# The thesis stack with IncSFA layers (torch_sfa.online.online_sfa_stack, kind=incsfa):
# covariance-free incremental SFA, O(D * whiten_dim) per frame instead of OnlineSFA's
# O(D^2). Fitted like features=sfa in the SFA phase (PCA to whiten_dim, exact SFA within),
# then learning from every online chunk in the RL phase (set online.frames > 0), with
# exponential forgetting (half_life frames) and a small exact solve after every chunk.
# When to use which: docs/guide/online.md; results: docs/results.md, "Online SFA".
defaults:
  - features_schema
  - /stack/online_sfa_stack_schema@stack
  - _self_
name: sfa_incsfa
source: frames
k: 8
select: slowest
standardize: true
rl_noise_std: 0.0
stack:
  _target_: torch_sfa.online.online_sfa_stack
  kind: incsfa
  layers: 5
  out_features: 32
  degree: 2
  noise_std: null
  noise_relative: null
  half_life: 96000     # frames (null: inf)
  window: null         # not used by IncSFA
  whiten_dim: 256      # principal directions kept per layer (clipped to its input width);
                       # on Pong 10x10, 64 or 128 lose the ball and the paddle (docs/results.md)
  align: procrustes    # procrustes | match | sign | none (torch_sfa.IncSFA)
