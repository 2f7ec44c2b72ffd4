# Linear SFA on the image data: the thesis stack's first layer alone (Noise -> SFA(32), no
# expansion), the policy on its 16 slowest outputs. Where objects do not overlap (ALE Pong's
# ball and paddles), a linear function of the pixels is a sum of functions of each object's
# position, so a linear policy on linear slow features can express "the paddle to the ball"
# (issue 14; docs/results.md, "Atari Pong from its pixels").
defaults:
  - sfa
  - _self_
name: sfa_linear
k: 16
stack:
  layers: 1
