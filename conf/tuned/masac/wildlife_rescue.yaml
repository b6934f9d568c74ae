# @package _global_
# MASAC's settings for Wildlife Rescue beyond conf/tuned/wildlife_rescue.yaml: MADDPG's actor lr
# (conf/tuned/maddpg/wildlife_rescue.yaml), not measured with MASAC.
train:
  actor_lr: 0.001
