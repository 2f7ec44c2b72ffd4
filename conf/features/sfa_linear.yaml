# Linear SFA on the image data: the thesis stack's first layer alone (Noise -> SFA(32), no
# expansion), the policy on its 8 slowest outputs. Where objects do not overlap (ALE Pong's
# ball and paddles), a function of the pixels that is linear in them is a sum of one
# function of each object's position, such as "the paddle to the ball" (issue 14;
# docs/results.md, "Atari Pong from its pixels").
defaults:
  - sfa
  - _self_
name: sfa_linear
stack:
  layers: 1
