# The thesis stack with a temporal layer (issue 15, torch_sfa/temporal_stacks.py): frame
# differences, a time-delay embedding or an echo-state reservoir before the first SFA
# (at: input) or after it (at: first_sfa), so slow features can carry velocities.
# The policy gets the k slowest outputs, standardized.
defaults:
  - features_schema
  - /stack/temporal_sfa_stack_schema@stack
  - _self_
name: temporal_sfa
source: frames
k: 8
select: slowest
standardize: true
rl_noise_std: 0.0
deltas: false         # true: the policy also sees y_t - y_(t-1) of its k features (2k inputs)
velocities: 0         # n > 0: the policy also sees n slow features of the outputs' time differences
stack:
  _target_: torch_sfa.temporal_stacks.temporal_sfa_stack
  temporal: difference  # none | difference | delay | echo_state
  at: input             # input (on the frames) | first_sfa (on the first SFA's outputs)
  frames: null          # delay: copies (null: 2), gap: steps between them (null: 1)
  gap: null
  units: null           # echo_state: reservoir size (null: 100), spectral_radius (0.9),
  spectral_radius: null # input_scaling (1.0, of the standardized input), leak_rate (1.0),
  input_scaling: null   # include_input (true: [x_t, h_t])
  leak_rate: null
  include_input: null
  layers: 5
  out_features: 32
  degree: 2
  noise_std: null
  noise_relative: null
