# @package _global_
# Cooperative Navigation with the paper's team reward (torchrl_pmic/envs/cooperative_navigation.py):
# VMAS, vectorised, 3 agents and 3 landmarks, 25-step episodes.
# The task only; the paper's settings for it: conf/tuned/cooperative_navigation.yaml.
env:
  name: cooperative_navigation
  num_envs: 128
  max_steps: 25
  n_agents: 3
collector:
  frames_per_batch: 3200  # one episode of each env
