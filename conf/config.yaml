# PMIC-MADDPG (examples/maddpg_pmic.py). Every key is checked against the schema in
# torchrl_pmic/config.py: a mistyped override is refused before anything runs.
defaults:
  - maddpg_pmic_schema
  - env: vmas_simple_spread
  - logger: csv
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
