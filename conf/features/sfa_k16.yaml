# The thesis stack (features=sfa) with the policy on its 16 slowest outputs: on cart-pole's
# balancing walk the pole's angle comes in at the 12th-16th slowest feature, after the
# cart's position and its harmonics (issue 15; docs/results.md, "Cart-pole from pixels").
defaults:
  - sfa
  - _self_
name: sfa_k16
k: 16
