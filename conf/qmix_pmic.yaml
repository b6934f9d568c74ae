# PMIC-QMIX (examples/qmix_pmic.py). Every key is checked against the schema in
# torchrl_pmic/experiments/config.py: a mistyped override is refused before anything runs.
# env=<task> picks the task (conf/env/) and with it the settings tuned for the task (conf/tuned/).
defaults:
  - qmix_pmic_schema
  - run_folders
  - env: vmas_simple_spread
  - optional tuned: ${env}  # conf/tuned/<task>.yaml: the task's settings every example reads
  - optional tuned/qmix: ${env}  # conf/tuned/qmix/<task>.yaml: the task's QMIX settings (none yet)
  - logger: csv
  - _self_
