# @package _global_
# The paper's MA-MuJoCo learning rates for the examples with an actor and a critic (maddpg_pmic,
# masac_pmic), loaded after conf/env/ (the `optional actor_critic: ${env}` default).
train:
  actor_lr: 0.0001
  critic_lr: 0.001
