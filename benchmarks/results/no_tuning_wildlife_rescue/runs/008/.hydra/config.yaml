seed: 3
device: cpu
threads: null
keep_freed_memory: true
total_frames: 1000000
resume: auto
resume_force: false
progress: false
env:
  name: wildlife_rescue
  num_envs: 40
  max_steps: 60
  n_agents: 2
  map: null
  kwargs: {}
collector:
  frames_per_batch: 4800
pmic:
  enabled: true
  alpha: 0.001
  beta: 0.01
  dual_buffer: true
  positive_capacity: 6000
  negative_capacity: 6000
  window: 1000
  segment_length: null
  warmup_transitions: 500
  warmup_report_frames: 100000
  positive_ties: replace_oldest
  estimator_interval: 1
  lr: 0.001
  batch_size: 1024
  weights: nats
  scale_momentum: 0.99
  estimate_floor: 0.1
  mine:
    bound: jsd
    hidden: 64
    embed_dim: 64
    activate_embeddings: true
    marginals: null
    implementation: fused_softplus
  club:
    hidden: 32
    log_var_bound: 1.0
eval:
  interval_frames: 100000
  episodes: 32
logger:
  backend: csv
  project: torchrl-pmic
  mode: offline
checkpoint:
  enabled: true
  interval_frames: 0
  keep: 2
model:
  hidden: 64
  depth: 2
  cells: null
  activation: relu
  fast_tanh: true
  share_actor_params: false
train:
  batch_size: 1024
  frames_per_update: 20
  replay_size: 300000
  warmup_frames: 1024
  gamma: 0.99
  tau: 0.001
  max_grad_norm: 0.5
  actor_lr: 0.001
  critic_lr: 0.001
  target_actor: true
exploration:
  noise: ou
  annealing_frames: 625000
  ou_theta: 0.15
  ou_sigma: 0.2
  ou_scale_init: 0.3
  ou_scale_end: 0.0
  sigma_init: 0.5
  sigma_end: 0.05
