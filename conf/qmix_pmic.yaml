# PMIC-QMIX (examples/qmix_pmic.py). The env/ and logger/ groups are the MADDPG example's;
# every key is checked against the schema in torchrl_pmic/experiments/config.py.
defaults:
  - qmix_pmic_schema
  - env: vmas_simple_spread
  - logger: csv
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
