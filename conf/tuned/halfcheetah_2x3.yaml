# @package _global_
# The paper's settings for MA-MuJoCo HalfCheetah 2x3 (conf/env/halfcheetah_2x3.yaml): its
# MA-MuJoCo settings (conf/tuned/mamujoco.yaml), and alpha and beta from its table
# ("2 agents HalfCheetah", PMIC-MADDPG).
defaults:
  - mamujoco
  - _self_

pmic:
  alpha: 0.1
  beta: 0.0001
