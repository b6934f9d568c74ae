"""The results page's statistics: which intervals overlap, the mean of the last fifth's evaluations with
its bootstrap interval, and the pre-registered comparisons' verdicts.

The tests themselves (Welch, the exact permutation test, Holm's correction) are :mod:`reproduction.statistics`';
this module applies them to what :mod:`reproduction.results_data` reads, as docs/preregistration.md fixed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reproduction.aggregate import bootstrap_mean_interval, collect
from reproduction.results_data import Arm
from reproduction.statistics import Comparison, compare, holm, noninferiority_test

__all__ = [
    "NO_TUNING_TASKS",
    "PREREGISTERED",
    "TIES_ALONE",
    "Entry",
    "LateMeans",
    "NoTuningTask",
    "NoTuningTest",
    "families",
    "finished_comparisons",
    "holm_adjusted_welch",
    "intervals_apart",
    "late_fifth_means",
    "no_tuning_tests",
    "overlap",
    "said",
]


def overlap(ra: dict, rb: dict) -> bool:
    """Whether two rows' 95 % intervals of the final mean overlap."""
    return float(ra["final_mean_ci_low"]) <= float(rb["final_mean_ci_high"]) and float(
        rb["final_mean_ci_low"]
    ) <= float(ra["final_mean_ci_high"])


@dataclass(frozen=True)
class Entry:
    """A comparison of docs/preregistration.md: its heading there, the arms, whether it is primary and in
    which family of Holm's correction, and the secondary measures the entry names.

    ``secondary`` holds the names of the measures the entry fixed beside the primary one: ``"S1"`` (the
    primary test on ``fresh_seeds`` alone), ``"S2"`` (the mean of the last fifth's evaluations), ``"S4"``
    (the exact Mann-Whitney test of the final returns), ``"S5"`` (the bonus and its terms against the
    training return) and ``"pooled"`` (the primary test on these runs pooled with those of the entry
    ``pooled_with``); any other figure the page gives beside it is post hoc. ``section`` is the entry's
    heading in docs/preregistration.md (``## <key>.`` unless given), where its commit and amendments are
    found."""

    key: str
    title: str
    a: Arm
    b: Arm
    primary: bool
    #: the seeds on which no measure was chosen (secondary S1), where some were reused
    fresh_seeds: tuple[int, ...] | None = None
    #: the family of primary comparisons whose Welch p-values Holm's correction adjusts together
    family: str | None = None
    secondary: tuple[str, ...] = ()
    #: the entry whose runs these are pooled with (secondary "pooled")
    pooled_with: str | None = None
    section: str | None = None

    @property
    def heading(self) -> str:
        """The start of the entry's heading line in docs/preregistration.md."""
        return self.section or f"## {self.key}."


#: the measures P1 fixed beside its primary one, and P2's and P3's "S2, S3, S4 and S5 as in P1"; P4 to P6 name S2, S4
#: and S5 (P4 also the pooled test); S3 is the experiments' IQM column, the mechanism measures are descriptive
_P1_SECONDARY = ("S1", "S2", "S3", "S4", "S5")
_AS_IN_P1 = ("S2", "S3", "S4", "S5")
_THIRD = ("S2", "S4", "S5")
#: P5's PMIC-QMIX at the paper's scale (alpha 0.01, beta 0.1); its runs say ``mine_bonus_floor=null`` (the paper's
#: bonus, the default) as Hydra writes it in overrides.yaml, which tells them from the secondary arm's floor of 0
_PAPER_SCALE = ("pmic.enabled=True", "pmic.alpha=0.01", "pmic.beta=0.1")
_P5_SEEDS = (0, 1, 2, 3, 4, 7, 8, 9, 10, 11)

#: docs/preregistration.md's comparisons, in its order
PREREGISTERED = [
    Entry(
        "P1",
        "PMIC-MADDPG against MADDPG on Predator-Prey 3",
        Arm("PMIC-MADDPG", "predator_prey", ("pmic.enabled=True",)),
        Arm("MADDPG", "predator_prey", ("pmic.enabled=False",)),
        primary=True,
        fresh_seeds=tuple(range(5, 15)),
        family="second campaign",
        secondary=_P1_SECONDARY,
    ),
    Entry(
        "P2",
        "PMIC-MADDPG against MADDPG on Predator-Prey 12",
        # pinned to the entry's seeds, so that seeds added to its folder never move its verdict or numbers
        Arm("PMIC-MADDPG", "predator_prey_12", ("pmic.enabled=True",), seeds=tuple(range(5))),
        Arm("MADDPG", "predator_prey_12", ("pmic.enabled=False",), seeds=tuple(range(5))),
        primary=True,
        family="second campaign",
        secondary=_AS_IN_P1,
    ),
    Entry(
        "P3",
        "PMIC-QMIX against QMIX on Predator-Prey 3 with discrete moves",
        Arm("PMIC-QMIX", "qmix_predator_prey", ("pmic.enabled=True",)),
        Arm("QMIX", "qmix_predator_prey", ("pmic.enabled=False",)),
        primary=True,
        family="second campaign",
        secondary=_AS_IN_P1,
    ),
    *(
        Entry(
            f"A{i}",
            f"{name} against the full method on Predator-Prey 3",
            Arm(name, "ablations", (override,)),
            Arm("PMIC-MADDPG", "predator_prey", ("pmic.enabled=True",), seeds=tuple(range(5))),
            primary=False,
            section="## Secondary comparisons: the ablations",
        )
        for i, (name, override) in enumerate(
            (
                ("maximise-only", "pmic.beta=0"),
                ("minimise-only", "pmic.alpha=0"),
                ("w/o Du-PCB", "pmic.dual_buffer=False"),
            ),
            start=1,
        )
    ),
    Entry(
        "P4",
        "PMIC-MADDPG against MADDPG on Predator-Prey 12, new seeds",
        Arm("PMIC-MADDPG", "predator_prey_12_confirm", ("pmic.enabled=True",), seeds=tuple(range(5, 15))),
        Arm("MADDPG", "predator_prey_12_confirm", ("pmic.enabled=False",), seeds=tuple(range(5, 15))),
        primary=True,
        family="third campaign",
        secondary=("pooled", *_THIRD),
        pooled_with="P2",
    ),
    Entry(
        "P5",
        "PMIC-QMIX at the paper's scale against QMIX on Predator-Prey 3 with discrete moves",
        Arm("PMIC-QMIX", "qmix_paper_scale", (*_PAPER_SCALE, "pmic.mine_bonus_floor=null"), seeds=_P5_SEEDS),
        Arm("QMIX", "qmix_paper_scale", ("pmic.enabled=False",), seeds=_P5_SEEDS),
        primary=True,
        family="third campaign",
        secondary=_THIRD,
    ),
    Entry(
        "P5b",
        "P5's secondary arm: PMIC-QMIX with MINE's value floored at 0 in the bonus against PMIC-QMIX at the "
        "paper's scale",
        Arm(
            "PMIC-QMIX, MINE floored at 0",
            "qmix_paper_scale_mine_floor",
            (*_PAPER_SCALE, "pmic.mine_bonus_floor=0"),
            seeds=tuple(range(5)),
        ),
        Arm("PMIC-QMIX", "qmix_paper_scale", (*_PAPER_SCALE, "pmic.mine_bonus_floor=null"), seeds=tuple(range(5))),
        primary=False,
        # "with each arm's bonus per episode and its MINE term over the last fifth beside it": S5's table
        secondary=("S5",),
        section="## P5.",
    ),  # fmt: skip
    Entry(
        "P6",
        "PMIC-MADDPG against MADDPG on Predator-Prey 24",
        Arm("PMIC-MADDPG", "predator_prey_24", ("pmic.enabled=True",), seeds=tuple(range(5))),
        Arm("MADDPG", "predator_prey_24", ("pmic.enabled=False",), seeds=tuple(range(5))),
        primary=True,
        family="third campaign",
        secondary=_THIRD,
    ),
]


def families() -> dict[str, list[str]]:
    """``{family: [its primary comparisons' keys]}``, in the order of :data:`PREREGISTERED`.

    Examples:
        >>> families()
        {'second campaign': ['P1', 'P2', 'P3'], 'third campaign': ['P4', 'P5', 'P6']}
    """
    out: dict[str, list[str]] = {}
    for entry in PREREGISTERED:
        if entry.primary:
            out.setdefault(entry.family, []).append(entry.key)
    return out


@dataclass(frozen=True)
class LateMeans:
    """One configuration's runs on the late-evaluation measure: how many, the evaluations each run had in
    the last fifth (the distinct counts), the mean over runs of each run's mean, and its 95 % interval."""

    runs: int
    counts: list[int]
    mean: float
    low: float
    high: float


def late_fifth_means(folder: Path, frames_per_run: int) -> dict[str, LateMeans]:
    """Per configuration of ``folder/runs``: each run's mean over its evaluations from 80 % of
    ``frames_per_run`` on, then the mean over seeds with a 95 % percentile-bootstrap interval (seed 0,
    the configurations in their order); ``{}`` where a run has no evaluation there."""
    start = 0.8 * frames_per_run
    rng = np.random.default_rng(0)
    means = {}
    for configuration, members in collect(folder / "runs").items():
        late = [run["returns"][run["frames"] >= start] for run in members]
        if any(len(values) == 0 for values in late):
            return {}
        per_run = np.array([values.mean() for values in late])
        low, high = bootstrap_mean_interval(per_run, rng)
        counts = sorted({len(values) for values in late})
        means[configuration] = LateMeans(len(members), counts, float(per_run.mean()), low, high)
    return means


def intervals_apart(a: LateMeans, b: LateMeans) -> bool:
    """Whether two configurations' intervals on the late-evaluation measure do not overlap."""
    return a.low > b.high or b.low > a.high


def finished_comparisons(read: dict[str, tuple[tuple[dict, int], tuple[dict, int]]]) -> dict[str, tuple[dict, dict]]:
    """Of ``{key: ((runs of a, planned), (runs of b, planned))}``, the comparisons whose every planned run has
    finished, as ``{key: (runs of a, runs of b)}``: only those get a verdict."""
    return {
        key: (a, b)
        for key, ((a, planned_a), (b, planned_b)) in read.items()
        if planned_a and planned_b and len(a) == planned_a and len(b) == planned_b
    }


def _welch_p(runs: tuple[dict, dict]) -> float:
    return compare(*([v["final"] for _, v in sorted(side.items())] for side in runs)).p_welch


def holm_adjusted_welch(
    finished: dict[str, tuple[dict, dict]], replaced: dict[str, float] | None = None
) -> dict[str, float]:
    """The primary comparisons' Welch p-values, Holm-corrected within each family (:func:`families`); an
    unfinished one enters its family at p = 1. ``replaced`` puts other p-values in some comparisons' place
    (P1's on its new seeds alone, for its caveat).

    Examples:
        >>> runs = ({0: {"final": 3.0}, 1: {"final": 4.0}, 2: {"final": 5.0}},
        ...         {0: {"final": 1.0}, 1: {"final": 2.0}, 2: {"final": 2.5}})
        >>> {key: round(p, 4) for key, p in holm_adjusted_welch({"P1": runs, "P4": runs}).items()}
        {'P1': 0.1327, 'P2': 1.0, 'P3': 1.0, 'P4': 0.1327, 'P5': 1.0, 'P6': 1.0}
    """
    replaced = replaced or {}
    adjusted = {}
    for keys in families().values():
        welch = [replaced[key] if key in replaced else _welch_p(finished[key]) if key in finished else 1.0
                 for key in keys]  # fmt: skip
        adjusted.update(zip(keys, holm(welch)))
    return adjusted


def said(result: Comparison, p_used: float) -> str:
    """The verdict in words: PMIC better or worse at 0.05 on ``p_used``, or no difference shown."""
    significant = p_used < 0.05
    return (
        "PMIC better" if significant and result.difference.estimate > 0
        else "PMIC worse" if significant else "no difference shown at 0.05"
    )  # fmt: skip


@dataclass(frozen=True)
class NoTuningTask:
    """One task of N1 (docs/preregistration.md): "PMIC, no tuning", the reproduction's weights and MADDPG
    there, and the non-inferiority margin (a fifth of MADDPG's gap to the random policy)."""

    task: str
    no_tuning: Arm
    reproduction: Arm
    maddpg: Arm
    margin: float


def _no_tuning_task(task: str, title: str, margin: float) -> NoTuningTask:
    seeds = tuple(range(5))
    return NoTuningTask(
        title,
        Arm("PMIC, no tuning", f"no_tuning_{task}", ("pmic.weights=reward_scale",)),
        Arm("PMIC-MADDPG", task, ("pmic.enabled=True",), seeds=seeds),
        Arm("MADDPG", task, ("pmic.enabled=False",), seeds=seeds),
        margin,
    )


#: N1's three tasks, with the margins its entry fixed
NO_TUNING_TASKS = [
    _no_tuning_task("cooperative_navigation", "Cooperative Navigation", 3.68),
    _no_tuning_task("predator_prey", "Predator-Prey 3", 5.48),
    _no_tuning_task("wildlife_rescue", "Wildlife Rescue", 1.02),
]

#: beside N1, secondary: the tie rule alone on Wildlife Rescue (its runs set no ``pmic.weights``: the
#: empty value selects them and not the no-tuning runs of the same folder) against the reproduction's weights
TIES_ALONE = (
    Arm(
        "PMIC-MADDPG, ties enter D+",
        "no_tuning_wildlife_rescue",
        ("pmic.positive_ties=replace_oldest", "pmic.weights="),
    ),
    NO_TUNING_TASKS[2].reproduction,
)


@dataclass(frozen=True)
class NoTuningTest:
    """One of N1's six tests: ``"NI"`` (no tuning not worse than the reproduction's weights by more than the
    margin, one-sided Welch) or ``"SUP"`` (no tuning against MADDPG, two-sided Welch), with the comparison's
    figures, the test's own p and its Holm-adjusted p over the six (``None`` until all six have their runs)."""

    kind: str
    task: NoTuningTask
    result: Comparison
    p: float
    p_holm: float | None

    @property
    def holds(self) -> bool:
        """The test's claim at 0.05 on the Holm-adjusted p (SUP: with a positive difference); False before."""
        if self.p_holm is None or self.p_holm >= 0.05:
            return False
        return self.kind == "NI" or self.result.difference.estimate > 0


def no_tuning_tests(finals: dict[str, tuple[list[float], list[float], list[float]]]) -> list[NoTuningTest]:
    """N1's tests from ``{task title: (no tuning's, the reproduction's, MADDPG's per-seed values)}`` of the
    tasks whose arms have finished; Holm's correction over the six once all three tasks are there.

    Examples:
        >>> finals = {task.task: ([5.0, 6.0, 7.0], [5.5, 6.5, 7.5], [1.0, 2.0, 2.5]) for task in NO_TUNING_TASKS}
        >>> [(test.kind, test.holds) for test in no_tuning_tests(finals)][:2]
        [('NI', True), ('SUP', True)]
    """
    tests = []
    for task in NO_TUNING_TASKS:
        if task.task not in finals:
            continue
        no_tuning, reproduction, maddpg = finals[task.task]
        tests.append(
            NoTuningTest(
                "NI",
                task,
                compare(no_tuning, reproduction),
                noninferiority_test(no_tuning, reproduction, task.margin)[2],
                None,
            )
        )
        against = compare(no_tuning, maddpg)
        tests.append(NoTuningTest("SUP", task, against, against.p_welch, None))  # fmt: skip
    if len(tests) == 2 * len(NO_TUNING_TASKS):
        adjusted = holm([test.p for test in tests])
        tests = [NoTuningTest(t.kind, t.task, t.result, t.p, p) for t, p in zip(tests, adjusted)]
    return tests
