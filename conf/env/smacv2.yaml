# @package _global_
# SMACv2 (StarCraft II) through TorchRL's SMACv2Env, for examples/qmix_pmic.py:
#   python examples/qmix_pmic.py env=smacv2 env.map=3s5z
# Needs StarCraft II and the smacv2 package (neither installs from PyPI); without them the run
# stops with one line saying what is missing. The map sets the agents and the episode length.
# The task only; the paper's settings for it: conf/tuned/smacv2.yaml.
env:
  name: smacv2
  map: 3s5z
  num_envs: 1
  max_steps: 150
collector:
  frames_per_batch: 150  # one episode
