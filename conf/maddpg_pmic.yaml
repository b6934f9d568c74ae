# PMIC-MADDPG (examples/maddpg_pmic.py). Every key is checked against the schema in
# torchrl_pmic/experiments/config.py: a mistyped override is refused before anything runs.
# env=<task> picks the task (conf/env/) and with it the settings tuned for the task (conf/tuned/).
defaults:
  - maddpg_pmic_schema
  - run_folders
  - env: vmas_simple_spread
  - optional tuned: ${env}  # conf/tuned/<task>.yaml: the task's settings every example reads
  - optional tuned/maddpg: ${env}  # conf/tuned/maddpg/<task>.yaml: the task's MADDPG settings
  - logger: csv
  - _self_
