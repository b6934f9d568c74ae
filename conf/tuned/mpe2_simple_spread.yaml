# @package _global_
# The settings for mpe2's simple_spread: the paper's for Cooperative Navigation, the same task, and
# fewer evaluation episodes (its evaluation envs run one after another, in a SerialEnv).
defaults:
  - cooperative_navigation
  - _self_

eval:
  episodes: 10
