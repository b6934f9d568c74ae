# @package _global_
# The settings for Wildlife Rescue (conf/env/wildlife_rescue.yaml), every example's.
# From the paper's appendix for Wildlife Rescue: MINE/CLUB lr 1e-3, replay 3e5, D+ and D- 6000
# transitions; alpha from its table ("Wildlife Rescue", PMIC-MADDPG).
# Where this file departs from the paper's MPE settings (measured with MADDPG, 288k frames, seed 0, on
# draft layouts of the scenario: the cat 0.29 from the start instead of 0.36, or all animals further):
# - actor lr 1e-3 (conf/tuned/maddpg/wildlife_rescue.yaml; MASAC's: conf/tuned/masac/);
# - gamma 0.99, not 0.95: the only reward comes at step 60, and 0.95^60 = 0.05;
# - one update per 20 frames, not per 100: with 1 per 100 (2880 updates) and with gamma 0.95
#   or 0.99 MADDPG settled on catching nothing (return 0); with 1 per 20 it reached deer/deer
#   in 72 % of the evaluation episodes.
# - beta 0.01, not the table's 0.1 (docs/wildlife-rescue.md, "PMIC's bonus per joint behaviour"):
#   at 0.1 the bonus per episode was -17 to -23 against training returns near 0 (3 seeds, 200k
#   frames), and its mean per joint outcome in the replay spread over 56 (-46.5 to +9.1, outcomes of
#   20 episodes or more), five times the largest payment (11): the bonus, not the task, decided. 0.01 is the
#   largest of the paper's grid (1, 0.1, 0.01, 0.001, 0.0001) under which neither the bonus per
#   episode nor that spread exceeds 11: -1.9 and -3.6 per episode, spread 5.7 and 4.6.
train:
  replay_size: 300000
  gamma: 0.99
  frames_per_update: 20
pmic:
  alpha: 0.001
  beta: 0.01
  lr: 0.001
  positive_capacity: 6000
  negative_capacity: 6000
