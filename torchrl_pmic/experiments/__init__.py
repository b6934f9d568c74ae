"""The experiment runner: what the examples run PMIC with (Hydra, logs, checkpoints).

The plugin (``torchrl_pmic``: buffers, estimators, losses, transform) needs none of this;
this wing is how this repository trains with it. One module per role:

- :mod:`~torchrl_pmic.experiments.config`: the examples' configs, each node validating itself;
- :mod:`~torchrl_pmic.experiments.environments`: the training and evaluation envs, the collector;
- :mod:`~torchrl_pmic.experiments.pmic`: :class:`PMIC`, which holds the plugin's parts an example builds
  for its loop and its reports;
- :mod:`~torchrl_pmic.experiments.qmix`: QMIX's team reward and one-hot action entries;
- :mod:`~torchrl_pmic.experiments.run`: :class:`Run`, the bookkeeping around a training loop;
- :mod:`~torchrl_pmic.experiments.checkpoint`, :mod:`~torchrl_pmic.experiments.rng`,
  :mod:`~torchrl_pmic.experiments.evaluation`, :mod:`~torchrl_pmic.experiments.logging`,
  :mod:`~torchrl_pmic.experiments.exploration`, :mod:`~torchrl_pmic.experiments.networks`: Run's tools
  and the algorithms' shared pieces;
- :mod:`~torchrl_pmic.experiments.memory`: the allocator option the examples use;
- :mod:`~torchrl_pmic.experiments.provenance`: the commit a run is made with, checked on resume.

The paper's experiments, campaigns, aggregation, statistics and timing are the reproduction side's, in a
checkout's ``benchmarks/reproduction/``: no run needs them, and the installed package does not hold them.

The algorithms and PMIC's parts are built in the examples' own files (``examples/*.py``), not here.
Nothing is imported here: ``import torchrl_pmic.experiments.run`` loads what a run needs only.
"""
