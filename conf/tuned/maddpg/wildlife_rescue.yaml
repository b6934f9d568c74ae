# @package _global_
# MADDPG's settings for Wildlife Rescue beyond conf/tuned/wildlife_rescue.yaml (which every example reads).
# Actor lr 1e-3, not the 1e-2 the paper's appendix gives for Wildlife Rescue: with MADDPG at 1e-2
# the evaluation return swung between +2.6 and -26 and ended at -25 (288k frames, seed 0).
train:
  actor_lr: 0.001
