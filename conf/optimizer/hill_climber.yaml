# Stochastic hill climber over the policy parameters (a simple baseline for FEM).
_target_: torch_sfa.optim.HillClimber
std: 0.1
