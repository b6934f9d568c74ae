# @package _global_
# The paper's settings for MA-MuJoCo, which conf/tuned/halfcheetah_*.yaml load: 200-100 networks,
# gamma 0.99, tau 0.002, batch 100, one update per frame, D+ and D- 5000 transitions routed as
# 50-step segments, MINE encoders of 100 units. Its learning rates (actor 1e-4, critic 1e-3) are
# the schema's defaults.
model:
  cells: [200, 100]
train:
  batch_size: 100
  frames_per_update: 1
  gamma: 0.99
  tau: 0.002
pmic:
  positive_capacity: 5000
  negative_capacity: 5000
  segment_length: 50
  batch_size: 100
  mine:
    hidden: 100
    embed_dim: 100
eval:
  episodes: 1
  interval_frames: 50000
