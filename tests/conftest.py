"""Set-up shared by every test module: torch's threads under pytest-xdist, and the stop signals'
handlers put back after each test.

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
import signal

import pytest
import torch

if os.environ.get("PYTEST_XDIST_WORKER"):
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    torch.set_num_threads(max(1, torch.get_num_threads() // workers))


@pytest.fixture(autouse=True)
def _restore_stop_signals():
    """A :class:`Run` holds SIGINT and SIGTERM from ``batches()`` to the end of ``finish()``; a test that
    stops between them (a kill stands in) leaves them held: the next test starts with pytest's own."""
    handlers = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    yield
    for signum, handler in handlers.items():
        signal.signal(signum, handler)
