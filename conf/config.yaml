# PMIC-MADDPG (examples/maddpg_pmic.py). Every key is checked against the schema in
# torchrl_pmic/experiments/config.py: a mistyped override is refused before anything runs.
defaults:
  - maddpg_pmic_schema
  - env: vmas_simple_spread
  - optional actor_critic: ${env}  # conf/actor_critic/<env>.yaml: settings only actor-critic examples read
  - logger: csv
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
