# Sweeps on this machine with hydra-submitit-launcher's local executor:
#   python examples/maddpg_pmic.py -m seed=0,1,2,3,4 pmic.enabled=true,false hydra/launcher=local
# submitit starts every job of the sweep at once, each in its own process. Each job runs torch with
# cpus_per_task threads (torchrl_pmic.experiments.run.set_threads): one thread per job keeps a 2-core
# machine from thrashing (two 2-thread PyTorch processes slow each other down 10-40x here).
defaults:
  - submitit_local

cpus_per_task: 1
timeout_min: 600
