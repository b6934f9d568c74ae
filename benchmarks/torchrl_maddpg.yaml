# Config template for TorchRL's own sota-implementations/multiagent/maddpg_iddpg.py
# (the torchrl wheel ships the script without its yaml). benchmarks/throughput.py loads
# this file, fills in the "???" entries marked "harness", writes the result to a temp dir
# as maddpg_iddpg.yaml and points the script at it with --config-path/--config-name.
# Every key below is read (or assigned, which Hydra's struct mode only allows for keys
# that exist) by maddpg_iddpg.py; the ones marked "script" are overwritten by it.

seed: 0

env:
  max_steps: 25                  # 25-step episodes
  scenario_name: simple_spread
  scenario:
    n_agents: 3
  device: ???                    # script: "cuda:0" if a GPU is visible, else "cpu"
  vmas_envs: ???                 # script: frames_per_batch // max_steps

model:
  shared_parameters: ???         # harness (--torchrl-shared-parameters); false: per-agent actors and critics
  centralised_critic: true       # MADDPG (false would be IDDPG)

collector:
  frames_per_batch: ???          # harness
  n_iters: ???                   # harness
  total_frames: ???              # script: frames_per_batch * n_iters

buffer:
  memory_size: ???               # script: frames_per_batch

loss:
  gamma: 0.95
  tau: 0.01

train:
  num_epochs: ???                # harness; gradient steps per batch =
  minibatch_size: ???            # harness;   num_epochs * (frames_per_batch // minibatch_size)
  lr: 1.0e-3
  max_grad_norm: 40.0
  device: ???                    # script: same rule as env.device

eval:
  evaluation_interval: 1000000   # never reached; evaluation also needs a logger backend
  evaluation_episodes: 1         # env_test is built with this many envs even when unused

logger:
  backend: ""                    # empty: no logger, hence no evaluation rollouts or videos
  project_name: null
  group_name: null
