# The thesis stack (section 3.2): Noise -> SFA(32) -> [Noise -> PolynomialExpansion(2) -> SFA(32)] x 4
# on the image data.  The policy gets the k slowest outputs, standardized.
defaults:
  - features_schema
  - /stack/sfa_stack_schema@stack
  - _self_
name: sfa
source: frames        # what the pipeline reads: frames (flattened images) | driving_force
k: 8                  # int | auto (slower than the slowest non-constant input) | all
select: slowest       # slowest: the k with the smallest eta | first: the first k outputs
standardize: true     # zero mean, unit variance on the collected data (SFA outputs are already)
rl_noise_std: 0.0     # Gaussian noise added to the standardized features during RL
deltas: false         # true: the policy also sees y_t - y_(t-1) of its k features (2k inputs)
velocities: 0         # n > 0: the policy also sees n slow features of the outputs' time differences
stack:                # built by calling _target_ with the other keys (null values: the default)
  _target_: torch_sfa.stacks.sfa_stack
  layers: 5
  out_features: 32
  degree: 2
  noise_std: null
  noise_relative: null
