# @package _global_
# A tiny run for tests and for checking an installation (seconds on a CPU).  Combine with a
# tiny task, e.g. `experiment=smoke task.image_size=5`.
collect:
  frames: 400
  envs: 4
analysis:
  frames: 400
rl:
  runs: 2
  episodes: 6
  popsize: 3
  max_steps: 50
  checkpoint_every: 1
logging:
  frames: 4
  progress: false
