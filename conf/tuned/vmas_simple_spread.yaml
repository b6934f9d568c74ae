# @package _global_
# The paper's settings for VMAS simple_spread: those of Cooperative Navigation, the same task.
defaults:
  - cooperative_navigation
  - _self_
