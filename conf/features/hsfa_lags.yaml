# features=hsfa with the network's last SFA breaking ties among its 8 slowest outputs (the
# policy's k) by lagged covariances (features.stack.top_lags / top_lag_outputs, torch_sfa.SFA's
# lags / lag_outputs): several of them are about equally slow, so SFA's basis among them is
# nearly arbitrary; within their span the lags choose outputs that change on different time
# scales (issue 13; docs/results.md, "Hierarchical SFA", session 23). On ALE Pong's default
# walk, where the ball is out of play for a third of the frames, the same rotation hurts the
# flat stacks (same section); on its just-in-time walk it helps (experiment=ale_pong_features).
defaults:
  - hsfa
  - _self_
name: hsfa_lags
stack:
  top_lags: [10, 20, 40]
  top_lag_outputs: 8
