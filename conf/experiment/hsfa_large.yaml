# @package _global_
# Issue 13: hierarchical SFA (features=hsfa) on large Pong frames, with an SFA-phase walk
# that returns 30% of the balls (task.walk.aim_prob 0.3; the default 0.2 is the flat
# stack's choice for table 4.1): the more balls the walk returns, the more linear the
# slowest function of ball x. Figures and the comparison: docs/results.md, "Hierarchical
# SFA".
#   python train.py experiment=hsfa_large                      # 100x100
#   python train.py experiment=hsfa_large task.image_size=200
defaults:
  - override /task: pong
  - override /features: hsfa
task:
  image_size: 100
  walk:
    aim_prob: 0.3
