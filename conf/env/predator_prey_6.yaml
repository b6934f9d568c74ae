# @package _global_
# Predator-Prey (torchrl_pmic/envs/predator_prey.py) with 6 learning predators, one scripted
# prey, view radius 0.25, +10 per contact, 25-step episodes; VMAS, vectorised.
# alpha and beta: the paper's table ("Predator Prey (6 Agents)", PMIC-MADDPG).
env:
  name: predator_prey
  num_envs: 128
  max_steps: 25
  n_agents: 6
collector:
  frames_per_batch: 3200
pmic:
  alpha: 0.01
  beta: 0.1
