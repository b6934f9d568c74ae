"""Set-up shared by every test module: torch's threads under pytest-xdist.

``pytest`` runs the suite in several worker processes (``-n auto`` in pyproject.toml). With
torch's default of one intra-op thread per core in each of them, the workers oversubscribe the
cores, and OpenMP's waiting threads slow every worker down several times over: on this
project's 2-core machine the estimator, objective, all-pairs, transform and buffer tests took
62 s so, against 20 s with the cores shared out. Each worker gets its share of torch's default
(at least one thread); a run without xdist keeps the default. The example runs the tests start
as subprocesses get one thread already (``tests/example_runs.py``).
"""

from __future__ import annotations

import os

import torch

if os.environ.get("PYTEST_XDIST_WORKER"):
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    torch.set_num_threads(max(1, torch.get_num_threads() // workers))
