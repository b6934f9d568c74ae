# The same sweeps on a SLURM cluster (hydra-submitit-launcher's slurm executor):
#   python examples/maddpg_pmic.py -m seed=0,1,2,3,4 pmic.enabled=true,false hydra/launcher=slurm \
#       hydra.launcher.partition=<yours> resume=auto hydra.sweep.dir=<a fixed folder>
# One job per run, cpus_per_task torch threads each (torchrl_pmic.experiments.run.set_threads).
# Preemption and time-outs: submitit requeues the job (a time-out up to max_num_timeout times; a preemption
# always) and reruns it with the same overrides in the same run directory. With resume=auto a run that
# finds a checkpoint there continues from it; give hydra.sweep.dir a fixed folder (the default holds the
# launch time), as benchmarks/reproduce.py --launcher slurm does.
defaults:
  - submitit_slurm

cpus_per_task: 2
mem_gb: 8
timeout_min: 600
max_num_timeout: 20
array_parallelism: 64
