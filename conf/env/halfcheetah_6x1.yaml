# @package _global_
# MA-MuJoCo HalfCheetah "6x1": six agents of one joint (conf/env/halfcheetah_2x3.yaml otherwise).
# The paper's settings for it: conf/tuned/halfcheetah_6x1.yaml.
defaults:
  - halfcheetah_2x3
  - _self_

env:
  name: halfcheetah_6x1
  n_agents: 6
