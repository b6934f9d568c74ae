# @package _global_
# The paper's settings for SMACv2 (conf/env/smacv2.yaml), from its appendix: D+ 500 and D- 3000
# transitions, estimator batch 128, one update per episode (150 frames). alpha and beta follow
# env.map, from its SMAC table (torchrl_pmic.experiments.config.SMAC_WEIGHTS: MMM2, MMM, 2s3z,
# 3s_vs_5z, 3s5z, 10m_vs_11m). (The paper also starts the MI reward after 100k steps; here
# pmic.warmup_transitions counts D+ transitions instead.)
train:
  frames_per_update: 150
pmic:
  alpha: ${smac_weight:${env.map},alpha}
  beta: ${smac_weight:${env.map},beta}
  positive_capacity: 500
  negative_capacity: 3000
  batch_size: 128
  warmup_transitions: 500
