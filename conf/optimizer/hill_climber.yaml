# Stochastic hill climber over the policy parameters (a simple baseline for FEM).
defaults:
  - hill_climber_schema
  - _self_
_target_: torch_sfa.optim.HillClimber
std: 0.1
