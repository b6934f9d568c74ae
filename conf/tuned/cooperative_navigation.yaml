# @package _global_
# The paper's settings for Cooperative Navigation (conf/env/cooperative_navigation.yaml, and the
# same task as VMAS's and mpe2's simple_spread); loaded after the task (`optional tuned: ${env}`).
# Every other option: the schema's defaults, the paper's MPE settings.
# alpha and beta: the paper's table ("Cooperative Navigation", PMIC-MADDPG).
pmic:
  alpha: 0.0001
  beta: 0.01
