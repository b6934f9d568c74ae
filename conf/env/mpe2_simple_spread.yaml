# @package _global_
# Cooperative navigation (simple_spread) from PettingZoo's mpe2 through TorchRL's
# PettingZooWrapper: one env per process step (about 800 frames/s here), so fewer envs.
# alpha and beta: the paper's table ("Cooperative Navigation", PMIC-MADDPG).
env:
  name: mpe2_simple_spread
  num_envs: 4
  max_steps: 25
  n_agents: 3
collector:
  frames_per_batch: 400
pmic:
  alpha: 0.0001
  beta: 0.01
eval:
  episodes: 10  # evaluation envs run one after another here (SerialEnv)
