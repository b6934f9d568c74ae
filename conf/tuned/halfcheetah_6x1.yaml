# @package _global_
# The paper's settings for MA-MuJoCo HalfCheetah 6x1 (conf/env/halfcheetah_6x1.yaml): its
# MA-MuJoCo settings (conf/tuned/mamujoco.yaml), and alpha and beta from its table
# ("6 agents HalfCheetah", PMIC-MADDPG).
defaults:
  - mamujoco
  - _self_

pmic:
  alpha: 0.1
  beta: 0.001
