# Fitness Expectation Maximization (Wierstra et al. 2008), the thesis' policy search.
# _target_ is called as _target_(center, **these keys, seed=...); null values: the default.
_target_: torch_sfa.optim.FEM
std: 1.0
