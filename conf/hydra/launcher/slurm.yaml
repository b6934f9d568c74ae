# The same sweeps on a SLURM cluster (hydra-submitit-launcher's slurm executor):
#   python examples/maddpg_pmic.py -m seed=0,1,2,3,4 pmic.enabled=true,false hydra/launcher=slurm \
#       hydra.launcher.partition=<yours>
# One job per run, cpus_per_task torch threads each (torchrl_pmic.experiments.run.set_threads).
defaults:
  - submitit_slurm

cpus_per_task: 2
mem_gb: 8
timeout_min: 600
array_parallelism: 64
