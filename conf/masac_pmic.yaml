# PMIC-MASAC (examples/masac_pmic.py). The env/ and logger/ groups are the MADDPG example's;
# every key is checked against the schema in torchrl_pmic/experiments/config.py.
defaults:
  - masac_pmic_schema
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
