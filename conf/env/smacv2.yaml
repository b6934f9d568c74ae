# @package _global_
# SMACv2 (StarCraft II) through TorchRL's SMACv2Env, for examples/qmix_pmic.py:
#   python examples/qmix_pmic.py env=smacv2 env.map=3s5z
# Needs StarCraft II and the smacv2 package (neither installs from PyPI); without them the run
# stops with one line saying what is missing.
# alpha and beta follow env.map, from the paper's SMAC table (torchrl_pmic.experiments.config.SMAC_WEIGHTS:
# MMM2, MMM, 2s3z, 3s_vs_5z, 3s5z, 10m_vs_11m); D+ 500 and D- 3000 transitions, estimator batch
# 128, as in the paper's appendix. (The paper also starts the MI reward after 100k steps; here
# pmic.warmup_transitions counts D+ transitions instead.)
env:
  name: smacv2
  map: 3s5z
  num_envs: 1
  max_steps: 150
collector:
  frames_per_batch: 150
train:
  frames_per_update: 150
pmic:
  alpha: ${smac_weight:${env.map},alpha}
  beta: ${smac_weight:${env.map},beta}
  positive_capacity: 500
  negative_capacity: 3000
  batch_size: 128
  warmup_transitions: 500
