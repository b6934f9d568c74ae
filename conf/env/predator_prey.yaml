# @package _global_
# Predator-Prey (torchrl_pmic/envs/predator_prey.py) with 3 learning predators, one scripted
# prey, view radius 0.25, +10 per contact, 25-step episodes; VMAS, vectorised.
# conf/env/predator_prey_<n>.yaml: the same task with n predators.
# The task only; the paper's settings for it: conf/tuned/predator_prey.yaml.
env:
  name: predator_prey
  num_envs: 128
  max_steps: 25
  n_agents: 3
collector:
  frames_per_batch: 3200  # one episode of each env
