# @package _global_
# The Pong grid of thesis section 3.4.2: image size x Pong easy / hard (8 jobs).
#   python train.py sweep=pong_grid            (add hydra/launcher=joblib for parallel jobs)
defaults:
  - override /task: pong
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      task: pong,pong_hard
      task.image_size: 5,10,20,50
