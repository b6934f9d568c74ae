# @package _global_
# MA-MuJoCo HalfCheetah "2x3", agent_obsk=0 (each agent sees only its own joints), the full
# MuJoCo state as the global "state"; 1000-step episodes (torchrl_pmic/envs/mamujoco.py).
# The paper's settings for MA-MuJoCo: 200-100 networks, critic lr 1e-3, actor lr 1e-4,
# gamma 0.99, tau 0.002, batch 100, D+ and D- 5000 transitions routed as 50-step segments;
# alpha and beta from its table ("2 agents HalfCheetah", PMIC-MADDPG).
# MaMuJoCo runs one env per process step (about 900 frames/s here): expect long runs.
env:
  name: halfcheetah_2x3
  num_envs: 1
  max_steps: 1000
  n_agents: 2
collector:
  frames_per_batch: 1000
model:
  cells: [200, 100]
train:
  batch_size: 100
  frames_per_update: 1
  gamma: 0.99
  tau: 0.002
pmic:
  alpha: 0.1
  beta: 0.0001
  positive_capacity: 5000
  negative_capacity: 5000
  segment_length: 50
  batch_size: 100
  mine:
    hidden: 100  # the paper: MINE encoders of 100 units on MA-MuJoCo
    embed_dim: 100
eval:
  episodes: 1
  interval_frames: 50000
