"""What each speed lever on PMIC's default path saves, timed against the computation it replaced in one process.

Between runs, or between two commits timed one after the other, this machine drifts by more
than a lever saves (docs/costs.md). Here the lever and the computation it replaced run on the
same estimators and the same D, D+ and D-, in alternating rounds (the order flipping each
round), so that the drift hits both alike; each round gives the mean milliseconds of
``--steps`` calls, and the saving is the mean of the paired differences, with a t-interval
and a bootstrap interval over the rounds, beside their median.

The levers:

- ``draw``: :meth:`PMIC.estimator_step <torchrl_pmic.experiments.pmic.PMIC.estimator_step>`
  takes D+'s and D-'s batches from their sampler and storage
  (:func:`torchrl_pmic.experiments.pmic.draw`) instead of ``ReplayBuffer.sample()``; bit for bit
  (``tests/test_levers.py``), on the default path.
- ``compile_step`` and ``compile_bonus``: ``pmic.compile=true`` (``PMIC(compile=True)``), the
  estimator step and D's sample with the bonus through ``torch.compile``, against the same
  modules eager; values within float32 rounding (``tests/test_compile.py``), an option. The
  first calls, which compile, are not timed.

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
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from functools import partial
from unittest import mock

import torch

import torchrl_pmic.experiments.pmic as pmic_module
from reproduction.statistics import bootstrap_interval, t_interval
from reproduction.timing import EXAMPLE_PMIC, Variant, warm_up
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.provenance import code_commit

Context = Callable[[Variant], AbstractContextManager]


@contextmanager
def compiled(variant: Variant) -> Iterator[None]:
    """The variant's estimators and their loss compiled as ``PMIC(compile=True)`` compiles them, inside the block.

    Compiled once, on the first entry (``nn.Module.compile``); outside the block the modules call their
    eager forward again (``nn.Module`` calls ``_compiled_call_impl`` only when it is set).
    """
    parts = variant.pmic_parts
    modules = [module for module in (parts.mi_loss, parts.transform.mine, parts.transform.club) if module is not None]
    cache = variant.__dict__.setdefault("_compiled_calls", {})
    for module in modules:
        if id(module) not in cache:
            module.compile()
            cache[id(module)] = module._compiled_call_impl
        module._compiled_call_impl = cache[id(module)]
    try:
        yield
    finally:
        for module in modules:
            module._compiled_call_impl = None


def _eager(variant: Variant) -> AbstractContextManager:
    return nullcontext()


#: per lever: what it times, the call it times on a :class:`~reproduction.timing.Variant`, a context in which
#: that call computes with the lever, and one in which it computes as it did before the lever
LEVERS: dict[str, tuple[str, Callable[[Variant], Callable[[], object]], Context, Context]] = {
    "draw": (
        "the estimator step (PMIC.estimator_step)",
        lambda variant: variant.pmic_parts.estimator_step,
        _eager,
        lambda variant: mock.patch.object(pmic_module, "draw", lambda buffer: buffer.sample()),
    ),
    "compile_step": (
        "the estimator step (PMIC.estimator_step), pmic.compile=true against eager",
        lambda variant: variant.pmic_parts.estimator_step,
        compiled,
        _eager,
    ),
    "compile_bonus": (
        "D's sample with the bonus (the transform's MINE and CLUB), pmic.compile=true against eager",
        lambda variant: variant.rb.sample,
        compiled,
        _eager,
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


def time_lever(
    call: Callable[[], object],
    now: Callable[[], AbstractContextManager],
    before: Callable[[], AbstractContextManager],
    rounds: int,
    steps: int,
):
    """``(now, before)``: per round, the mean ms of ``steps`` calls with the lever and without it (alternating)."""
    now_ms, before_ms = [], []
    for round_ in range(rounds):
        sides = [("now", now), ("before", before)]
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
    for name in args.levers:  # the first calls pay for allocations (and compiling) the others reuse
        _, call, now, before = LEVERS[name]
        for context in (now, before):
            with context(variant):
                start = time.perf_counter()
                mean_ms(call(variant), 5)
            if name.startswith("compile") and context is now:
                print(f"{name}: the first 5 calls (compiling) took {time.perf_counter() - start:.1f} s")
    print(f"D {len(variant.rb)}, D+ {len(variant.rb.positive)}, D- {len(variant.rb.negative)} transitions")
    print(f"{args.rounds} rounds of {args.steps} calls per side, the order flipping each round; ms per call")
    for name in args.levers:
        what, call, now, before = LEVERS[name]
        now_ms, before_ms = time_lever(
            call(variant), partial(now, variant), partial(before, variant), args.rounds, args.steps
        )
        saved = [b - n for b, n in zip(before_ms, now_ms)]
        print(
            f"{name}: {what}: now {statistics.median(now_ms):.3f}, before {statistics.median(before_ms):.3f} "
            f"(medians of the rounds); saved per call, mean {_ms(t_interval(saved))} (t), "
            f"{_ms(bootstrap_interval(saved))} (bootstrap); median {statistics.median(saved):.3f}"
        )
    variant.close()


if __name__ == "__main__":
    main()
