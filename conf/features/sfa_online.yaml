# The thesis stack with OnlineSFA layers (torch_sfa.online.online_sfa_stack): fitted like
# features=sfa in the SFA phase, then learning online in the RL phase from `online.frames`
# walk frames per generation (set online.frames > 0).  Each OnlineSFA forgets with a
# half-life of `half_life` frames and re-solves every `solve_every` frames; the fitted data
# count as the most recent half_life / ln 2 frames.  Results: docs/results.md, "Online SFA".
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
  half_life: 96000.0
  solve_every: 16000
