# @package _global_
# MA-MuJoCo HalfCheetah "2x3", agent_obsk=0 (each agent sees only its own joints), the full
# MuJoCo state as the global "state"; 1000-step episodes (torchrl_pmic/envs/mamujoco.py).
# MaMuJoCo runs one env per process step (about 900 frames/s here): expect long runs.
# The task only; the paper's settings for it: conf/tuned/halfcheetah_2x3.yaml.
env:
  name: halfcheetah_2x3
  num_envs: 1
  max_steps: 1000
  n_agents: 2
collector:
  frames_per_batch: 1000  # one episode
