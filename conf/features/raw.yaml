# Raw pixels (standardized; constant pixels pass through unscaled) - only sensible for tiny
# images, e.g. task.image_size=5.
defaults:
  - features_schema
  - _self_
name: raw
source: frames
k: all
select: first
standardize: true
rl_noise_std: 0.0
stack: null
