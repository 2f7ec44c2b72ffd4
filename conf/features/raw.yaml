# Raw pixels (standardized; constant pixels pass through unscaled) - only sensible for tiny
# images, e.g. task.image_size=5.
name: raw
source: frames
k: all
select: first
standardize: true
rl_noise_std: 0.0
stack: null
