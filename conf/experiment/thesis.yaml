# @package _global_
# The thesis' RL budget (figure 4.9): 100 independent runs x 5000 episodes.
rl:
  runs: 100
  episodes: 5000
  checkpoint_every: 20
