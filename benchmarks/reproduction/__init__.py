"""The reproduction side's shared modules: what the scripts in ``benchmarks/`` run the paper's experiments,
time the examples and write the results page with.

A script runs as ``python benchmarks/<script>.py``, which puts ``benchmarks/`` first on its path, so it
imports these as ``from reproduction.campaign import ...``. Scripts import this package and
``torchrl_pmic``, never each other; ``torchrl_pmic`` imports nothing from here, and a pip-installed
``torchrl_pmic`` does not hold it (it lives only in a checkout). One module per role:

- :mod:`reproduction.paper`: the paper's experiments, as ``benchmarks/reproduce.py`` runs them;
- :mod:`reproduction.campaign`: an experiment's runs over several invocations (milestones, compact resume
  state);
- :mod:`reproduction.aggregate`: a sweep's learning curves and final-performance intervals
  (``benchmarks/aggregate.py``);
- :mod:`reproduction.statistics`: the pre-registered tests (docs/preregistration.md);
- :mod:`reproduction.run_configs`: the committed runs' saved configs read on today's schema (the options
  renamed, merged or dropped since the runs were made);
- :mod:`reproduction.timing`: the examples' training timed as a user runs it, or part by part
  (``benchmarks/overhead.py``, ``benchmarks/floors.py``, ``benchmarks/time_table.py``).

Nothing is imported here: ``import reproduction.paper`` loads the experiment table only.
"""
