"""What each speed lever on PMIC's default path saves, timed against the computation it replaced in one process.

Between runs, or between two commits timed one after the other, this machine drifts by more
than a lever saves (docs/costs.md). Here the lever and the computation it replaced run on the
same estimators and the same D, D+ and D-, in alternating rounds (the order flipping each
round), so that the drift hits both alike; each round gives the mean milliseconds of
``--steps`` calls, and the saving is the mean of the paired differences, with a t-interval
and a bootstrap interval over the rounds, beside their median.

The levers (each computes the same values bit for bit: ``tests/test_levers.py``):

- ``draw``: :meth:`PMIC.estimator_step <torchrl_pmic.experiments.pmic.PMIC.estimator_step>`
  takes D+'s and D-'s batches from their sampler and storage
  (:func:`torchrl_pmic.experiments.pmic.draw`) instead of ``ReplayBuffer.sample()``.

The setup is ``benchmarks/floors.py``'s (b): Predator-Prey 3, 128 envs, batch 1024, PMIC as
``examples/maddpg_pmic.py`` runs it (``reproduction.timing.EXAMPLE_PMIC``), D filled by the
exploring policy until D+ is past its warm-up.

    python benchmarks/levers.py                       # about a minute on a 2-core CPU
    python benchmarks/levers.py --rounds 4 --steps 5  # a quick look
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from unittest import mock

import torch

import torchrl_pmic.experiments.pmic as pmic_module
from reproduction.statistics import bootstrap_interval, t_interval
from reproduction.timing import EXAMPLE_PMIC, Variant, warm_up
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.provenance import code_commit

#: per lever: what it times, the call it times on a :class:`~reproduction.timing.Variant`, and a context in
#: which that call computes as it did before the lever
LEVERS: dict[str, tuple[str, Callable[[Variant], Callable[[], object]], Callable[[], AbstractContextManager]]] = {
    "draw": (
        "the estimator step (PMIC.estimator_step)",
        lambda variant: variant.pmic_parts.estimator_step,
        lambda: mock.patch.object(pmic_module, "draw", lambda buffer: buffer.sample()),
    ),
}


def mean_ms(call: Callable[[], object], steps: int) -> float:
    """Mean wall-clock milliseconds of ``steps`` calls of ``call``."""
    start = time.perf_counter()
    for _ in range(steps):
        call()
    return 1000 * (time.perf_counter() - start) / steps


def _ms(interval) -> str:
    return f"{interval.estimate:.3f} [{interval.low:.3f}, {interval.high:.3f}]"


def time_lever(call: Callable[[], object], before: Callable[[], AbstractContextManager], rounds: int, steps: int):
    """``(now, before)``: per round, the mean ms of ``steps`` calls with the lever and without it (alternating)."""
    now_ms, before_ms = [], []
    for round_ in range(rounds):
        sides = [("now", nullcontext), ("before", before)]
        for side, context in sides if round_ % 2 == 0 else sides[::-1]:
            with context():
                (now_ms if side == "now" else before_ms).append(mean_ms(call, steps))
    return now_ms, before_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=40, help="alternations of the lever and its former computation")
    parser.add_argument("--steps", type=int, default=20, help="calls timed per side and round")
    parser.add_argument("--levers", nargs="*", default=list(LEVERS), choices=list(LEVERS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.rounds < 2 or args.steps < 1:
        raise SystemExit(f"error: --rounds must be 2 or more and --steps 1 or more, got {args.rounds}, {args.steps}")
    keep_freed_memory()  # as the examples do
    print(f"# python benchmarks/levers.py {' '.join(sys.argv[1:])}  (commit {code_commit()})".rstrip())
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    variant = Variant(EXAMPLE_PMIC, num_envs=128, seed=args.seed, env_name="predator_prey")
    warm_up([variant])
    for name in args.levers:  # the first calls pay for allocations the others reuse
        mean_ms(LEVERS[name][1](variant), 5)
    print(f"D {len(variant.rb)}, D+ {len(variant.rb.positive)}, D- {len(variant.rb.negative)} transitions")
    print(f"{args.rounds} rounds of {args.steps} calls per side, the order flipping each round; ms per call")
    for name in args.levers:
        what, call, before = LEVERS[name]
        now_ms, before_ms = time_lever(call(variant), before, args.rounds, args.steps)
        saved = [b - n for b, n in zip(before_ms, now_ms)]
        print(
            f"{name}: {what}: now {statistics.median(now_ms):.3f}, before {statistics.median(before_ms):.3f} "
            f"(medians of the rounds); saved per call, mean {_ms(t_interval(saved))} (t), "
            f"{_ms(bootstrap_interval(saved))} (bootstrap); median {statistics.median(saved):.3f}"
        )
    variant.close()


if __name__ == "__main__":
    main()
