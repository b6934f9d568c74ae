# @package _global_
# Wildlife Rescue, the paper's motivating example (torchrl_pmic/envs/wildlife_rescue.py): two
# rescuers, a tiger, a deer and a cat; the paper's end-of-episode reward matrix, T_c = 8, T = 60;
# VMAS, vectorised; examples/qmix_pmic.py runs its discrete variant (continuous_actions=False).
# The task only; the settings for it: conf/tuned/wildlife_rescue.yaml.
env:
  name: wildlife_rescue
  num_envs: 40
  max_steps: 60
  n_agents: 2
collector:
  frames_per_batch: 4800  # two episodes of each env
