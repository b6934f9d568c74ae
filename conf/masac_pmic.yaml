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
    # a new folder; resume=<a run's folder> goes on in that folder (the resolvers: torchrl_pmic/experiments/config.py)
    dir: ${resume_run_dir:${resume},outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}}
  # no .hydra/ when resuming into a run's folder: its .hydra/ keeps the options the run was started with
  output_subdir: ${resume_output_subdir:${resume}}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
