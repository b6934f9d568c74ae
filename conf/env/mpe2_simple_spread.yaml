# @package _global_
# Cooperative navigation (simple_spread) from PettingZoo's mpe2 through TorchRL's
# PettingZooWrapper: one env per process step (about 800 frames/s here), so fewer envs.
# The task only; the settings for it: conf/tuned/mpe2_simple_spread.yaml.
env:
  name: mpe2_simple_spread
  num_envs: 4
  max_steps: 25
  n_agents: 3
collector:
  frames_per_batch: 400  # four episodes of each env
