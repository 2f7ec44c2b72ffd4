# features=sfa_k16 with the thesis stack's last SFA breaking ties by lagged covariances
# (features.stack.top_lags, torch_sfa.SFA's lags): on cart-pole's balancing walk the pole's
# angle is otherwise spread over several about equally slow outputs, and its difference is
# then a poor angular velocity (issue 15; docs/results.md, "Cart-pole from pixels").
defaults:
  - sfa_k16
  - _self_
name: sfa_k16_lags
stack:
  top_lags: [10, 20, 40]
