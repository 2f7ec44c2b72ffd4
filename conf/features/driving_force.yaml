# The bare driving force (the true game state) as features: no fitted stack, only
# standardization fitted on the collected data (its components have very different scales).
defaults:
  - features_schema
  - _self_
name: driving_force
source: driving_force
k: all
select: first
standardize: true
rl_noise_std: 0.0
deltas: false         # true: the policy also sees y_t - y_(t-1) of its k features (2k inputs)
velocities: 0         # n > 0: the policy also sees n slow features of the outputs' time differences
components: null      # driving-force names the pipeline reads, e.g. [ball_x, ball_y, paddle_y]; null: all
stack: null
