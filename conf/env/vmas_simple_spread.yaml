# @package _global_
# Cooperative navigation (simple_spread) on VMAS: vectorised, 3 agents, 25-step episodes.
# alpha and beta: the paper's table ("Cooperative Navigation", PMIC-MADDPG).
env:
  name: vmas_simple_spread
  num_envs: 128
  max_steps: 25
  n_agents: 3
collector:
  frames_per_batch: 3200
pmic:
  alpha: 0.0001
  beta: 0.01
