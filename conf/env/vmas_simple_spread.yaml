# @package _global_
# Cooperative navigation (simple_spread) on VMAS: vectorised, 3 agents, 25-step episodes.
# The task only; the paper's settings for it: conf/tuned/vmas_simple_spread.yaml.
env:
  name: vmas_simple_spread
  num_envs: 128
  max_steps: 25
  n_agents: 3
collector:
  frames_per_batch: 3200  # one episode of each env
