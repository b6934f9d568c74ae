"""Every figure throughput.py prints is measured: a long run no longer than the short one is run again;
variants timed side by side take turns in an order that flips every round."""

import math

import pytest

from reproduction import timing


def _runs(walls):
    """A fake ``run(iters)``: ``iters * 100`` frames in the next wall time of ``walls``, its own fps 7.0."""
    walls = iter(walls)
    calls = []

    def run(iters):
        calls.append(iters)
        return iters * 100, next(walls), 7.0

    return run, calls


def test_a_long_run_that_took_no_longer_is_run_again_twice_as_long():
    # the first pair: the long run (10 iterations) took less than the short one (2) under load
    run, calls = _runs([5.0, 4.0, 5.0, 9.0])
    fps, own = timing.measure_variant("off", run, 2, 10, retries=2)
    assert calls == [2, 10, 2, 20]
    assert fps == pytest.approx((2000 - 200) / (9.0 - 5.0)) and own == 7.0


def test_a_variant_never_measured_fails_the_benchmark_rather_than_print_nan():
    run, calls = _runs([5.0, 4.0] * 3)
    with pytest.raises(timing.NotMeasured, match=r"off: frames/s not measured in 3 tries .* last 40 collector"):
        timing.measure_variant("off", run, 2, 10, retries=2)
    assert calls == [2, 10, 2, 20, 2, 40]


def test_a_measured_pair_is_run_once():
    run, calls = _runs([5.0, 9.0])
    fps, _ = timing.measure_variant("torchrl", run, 2, 10, retries=2)
    assert calls == [2, 10] and not math.isnan(fps)


class _Variant:
    """A fake :class:`timing.Variant`: ``run`` records its name and collects one batch per call."""

    frames_per_batch = 100

    def __init__(self, name, log):
        self.name, self.log = name, log

    def run(self, batches, timer):
        self.log.append(self.name)
        return batches * self.frames_per_batch


def test_alternating_variants_flip_their_order_every_round():
    log = []
    variants = {name: _Variant(name, log) for name in ("maddpg", "pmic", "pmic-compile")}
    timers, frames, elapsed = timing.time_alternating(variants, chunks=4, frames=800)
    assert log == ["maddpg", "pmic", "pmic-compile", "pmic-compile", "pmic", "maddpg"] * 2
    assert frames == dict.fromkeys(variants, 800)  # two batches per round, four rounds
    assert set(timers) == set(elapsed) == set(variants) and all(seconds > 0 for seconds in elapsed.values())
