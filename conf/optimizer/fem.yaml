# Fitness Expectation Maximization (Wierstra et al. 2008), the thesis' policy search.
# _target_ is called as _target_(center, **these keys, seed=...); null values: the default
# of torch_sfa.optim.fem.DEFAULTS (window 50, forget 0.25, cov_forget 0.035, inflation 1.4).
#
# std / inflation: tuned for the RL phase, whose fitness (one Pong episode) is very noisy;
# the library defaults (std 1.0, inflation 1.4) suit noise-free functions.  The comparison
# is in docs/results_rl.md (the FEM settings tried on the driving force).
defaults:
  - fem_schema
  - _self_
_target_: torch_sfa.optim.FEM
std: 0.5
inflation: 1.2
# min_std: lower bound on the RMS std of the search distribution (null: none).  It keeps a
# 17-parameter search on slow features from collapsing early (experiment=near_optimal).
min_std: null
# restart_below / restart_after: a search whose mean fitness over its last `window` samples
# is still below restart_below after restart_after samples since its (re)start begins again
# from the start (torch_sfa.optim.fem; null: no restarts).  experiment=near_optimal sets them.
restart_below: null
restart_after: null
