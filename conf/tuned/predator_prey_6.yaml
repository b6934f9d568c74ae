# @package _global_
# The paper's settings for Predator-Prey with 6 predators (conf/env/predator_prey_6.yaml); loaded after the
# task (`optional tuned: ${env}`). Every other option: the schema's defaults, the paper's MPE settings.
# alpha and beta: the paper's table ("Predator Prey (6 Agents)", PMIC-MADDPG).
pmic:
  alpha: 0.01
  beta: 0.1
