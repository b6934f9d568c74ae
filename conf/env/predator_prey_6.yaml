# @package _global_
# Predator-Prey (conf/env/predator_prey.yaml) with 6 learning predators.
# The paper's settings for it: conf/tuned/predator_prey_6.yaml.
defaults:
  - predator_prey
  - _self_

env:
  n_agents: 6
