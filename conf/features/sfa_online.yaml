# The thesis stack with OnlineSFA layers (torch_sfa.online.online_sfa_stack): fitted like
# features=sfa in the SFA phase, then learning online in the RL phase from `online.frames`
# walk frames per generation (set online.frames > 0).  Each OnlineSFA keeps exactly the
# last `window` frames (or forgets with a `half_life`, not both) and re-solves every
# `solve_every` frames; with online.schedule=swap (or sweep) and window = solve_every each
# solve is batch SFA on the last block (the collect.frames of the batch fit), one layer at
# a time; swap serves the refitted stack whole once the top layer has solved.
# Results: docs/results.md, "Online SFA".
defaults:
  - features_schema
  - /stack/online_sfa_stack_schema@stack
  - _self_
name: sfa_online
source: frames
k: 8
select: slowest
standardize: true
rl_noise_std: 0.0
stack:
  _target_: torch_sfa.online.online_sfa_stack
  layers: 5
  out_features: 32
  degree: 2
  noise_std: null
  noise_relative: null
  half_life: null      # frames (null: inf); exclusive with window
  window: 96000        # frames
  solve_every: 96000   # frames
  align: match         # match | procrustes | sign | none (torch_sfa.OnlineSFA)
