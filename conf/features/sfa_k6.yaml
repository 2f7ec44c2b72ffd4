# The thesis stack (features=sfa) with the policy on its 6 slowest outputs instead of 8:
# a 7-parameter search where the linear readout of the 6 still plays Pong easy well
# (issue 15; docs/results.md, "What the gap to the driving force is made of").
defaults:
  - sfa
  - _self_
name: sfa_k6
k: 6
