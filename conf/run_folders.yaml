# @package _global_
# Where the examples' runs go (every example's primary config loads this).
hydra:
  run:
    # a new folder; resume=<a run's folder> goes on in that folder (the resolvers: torchrl_pmic/experiments/config.py)
    dir: ${resume_run_dir:${resume},outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}}
  # no .hydra/ when resuming into a run's folder: its .hydra/ keeps the options the run was started with
  output_subdir: ${resume_output_subdir:${resume}}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
