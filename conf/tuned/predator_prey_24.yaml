# @package _global_
# The paper's settings for Predator-Prey with 24 predators (conf/env/predator_prey_24.yaml); loaded after the
# task (`optional tuned: ${env}`). Every other option: the schema's defaults, the paper's MPE settings.
# alpha and beta: the paper's table ("Predator Prey (24 Agents)", PMIC-MADDPG).
pmic:
  alpha: 0.01
  beta: 0.1
