"""The results page, docs/RESULTS.md: its sections in words and tables, from what
:mod:`reproduction.results_data` reads and :mod:`reproduction.results_statistics` computes.

The paper's figures are those of ``../shared/REFERENCE-NOTES.md`` (read off the authors' plots), kept in
:data:`PAPER` with that source. An experiment without results is listed as not yet run.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

from reproduction.aggregate import collect
from reproduction.campaign import NO_END_RECORDED
from reproduction.paper import REUSE, method_name
from reproduction.results_data import (
    arm_runs,
    arm_shaping,
    batch_club,
    club_term_source,
    current_defaults,
    curve,
    entry_commit,
    entry_commits,
    first_config,
    last_value,
    mean_random_return,
    nearest,
    random_mean,
    read_csv,
    resume_counts,
    run_config,
    run_overrides,
    shaping_means,
    shaping_rows,
    warmup_of,
)
from reproduction.results_statistics import (
    NO_TUNING_TASKS,
    PREREGISTERED,
    TIES_ALONE,
    Entry,
    families,
    finished_comparisons,
    holm_adjusted_welch,
    intervals_apart,
    late_fifth_means,
    no_tuning_tests,
    overlap,
    said,
)
from reproduction.statistics import Comparison, compare

__all__ = ["ResultsPage", "write_page"]

#: the checkout the results belong to (docs/preregistration.md's history is read from its git log)
ROOT = Path(__file__).resolve().parents[2]

#: Final training returns read off the authors' plots (REFERENCE-NOTES.md), and the paper's time table.
PAPER: dict[str, dict[str, float]] = {
    "wildlife_rescue": {"MADDPG": 4.3, "PMIC-MADDPG": 8},
    "cooperative_navigation": {"MADDPG": -143, "PMIC-MADDPG": -113},
    "predator_prey": {"MADDPG": 31, "PMIC-MADDPG": 42},
    "predator_prey_6": {"MADDPG": 42, "PMIC-MADDPG": 69},
    "predator_prey_12": {"MADDPG": 37, "PMIC-MADDPG": 107},
    "predator_prey_24": {"MADDPG": 7, "PMIC-MADDPG": 53},
    "time_table": {"MADDPG s/1000 steps": 24.43, "PMIC-MADDPG s/1000 steps": 30.96},
}

#: The authors' code on its MPE predator-prey with 3 predators (seed 1): its mean CLUB per sample on the
#: sampled batches, in nats, at these environment steps (measured with a log of its no-grad CLUB term; the
#: figures of the project's issue on estimator scale). Their bonus per 25-step episode is about
#: -beta * 25 * CLUB (their MINE term, about 0.3 nats times alpha = 0.01, is below 0.1 per episode).
AUTHORS_CLUB_PREDATOR_PREY = {
    50_000: 0.26,
    75_000: 0.72,
    100_000: 0.93,
    150_000: 1.26,
    200_000: 1.48,
    300_000: 2.26,
    400_000: 3.43,
    450_000: 3.54,
}

#: The same for the authors' code on its 12-predator predator-prey (seed 1, alpha = beta = 0.1, stopped at
#: 144,700 environment steps): the means over its updates within 3,200 steps of each step, and at 143,000 over
#: its last 32 updates (141,600-144,700), from benchmarks/results/authors-predator-prey-12-scale.txt.
AUTHORS_CLUB_PREDATOR_PREY_12 = {
    50_000: 1.88,
    75_000: 2.15,
    100_000: 1.86,
    143_000: 2.38,
}

#: experiment -> (the authors' figures above, their predators, the file they come from)
AUTHORS_CLUB = {
    "predator_prey": (AUTHORS_CLUB_PREDATOR_PREY, 3, None),
    "predator_prey_12": (AUTHORS_CLUB_PREDATOR_PREY_12, 12, "authors-predator-prey-12-scale.txt"),
}

#: the experiments of benchmarks/reproduce.py, in the order of the page
EXPERIMENTS = [
    "wildlife_rescue",
    "cooperative_navigation",
    "predator_prey",
    "predator_prey_6",
    "predator_prey_12",
    "predator_prey_24",
    "qmix_predator_prey",
    "halfcheetah_6x1",
    "halfcheetah_2x3",
    "exploration",
    "ablations",
]

#: earlier sweeps kept beside the campaign that replaced them: folder -> the experiment they are of
EARLIER = {
    "predator_prey_480k": "predator_prey",
    "cooperative_navigation_480k": "cooperative_navigation",
    "ablations_cooperative_navigation_480k": "ablations",
    "wildlife_rescue_192k": "wildlife_rescue",
    "wildlife_rescue_uncalibrated": "wildlife_rescue",
}

SCALE_NOTES = {
    "cooperative_navigation": (
        "Scale: our `cooperative_navigation` return is the paper's team reward summed over the 25 steps. "
        "The authors' -143 and -113 look like a return summed over the three agents "
        "as well, so the two columns are not on one scale; compare the ordering, not the values."
    ),
    "predator_prey": (
        "Scale: +10 per predator-prey contact per step, shared by the team, summed over 25 steps; the authors' "
        "plot appears to use the same reward."
    ),
    "wildlife_rescue": (
        "Scale: one end-of-episode payment from the paper's matrix; the authors' plot shows the same quantity."
    ),
}

TEST_HEADER = [
    "| test | seeds | final eval return: mean [95% t-interval] | mean [95% bootstrap] | difference [95% Welch "
    "t-interval] | difference [95% bootstrap] | Welch p | exact permutation p | exact Mann-Whitney p |",
    "|---|---|---|---|---|---|---|---|---|",
]

#: what the frozen returns mean on Wildlife Rescue (its payment matrix, torchrl_pmic/envs/wildlife_rescue.py)
WILDLIFE_RETURNS = (
    ", a sub-optimal one wherever it is below 11: the matrix pays 11 for tiger/tiger, 7 for deer/deer, 6 for "
    "one rescuer on the deer and one on the cat, 5 for cat/cat."
)

#: committed results folders that are not an experiment's section above: what each is, and where it is read
OTHER_RESULTS = {
    "levers-2026-12-24": "Issue 33's first sitting: floors.py and throughput.py alternately before and after "
    "bit-identical changes to the estimator step ([costs.md](costs.md)).",
    "levers-2026-12-24b": "Issue 33's second sitting: levers.py (the D+/D- draw and a fused CLUB likelihood, each "
    "timed in one process against what it replaces), then floors.py and throughput.py before and after the draw "
    "([costs.md](costs.md)).",
    "levers-2026-12-24c": "Issue 33's third sitting: pmic.compile (the estimators' step and the bonus through "
    "torch.compile) against eager, by levers.py, floors.py --compile and throughput.py in one process or "
    "rotation each ([costs.md](costs.md)).",
    "levers-2026-12-24d": "Issue 33's fourth sitting, the protocol's five repeats: floors.py --compile --rounds 5 and "
    "throughput.py --repeats 5 with PMIC on compiled and eager ([costs.md](costs.md)).",
    "num_envs": "Collection speed against the number of vectorised environments ([costs.md](costs.md)).",
    "num_envs_256": "Predator-Prey 3 with 128 against 256 environments: PMIC's bonus three times larger with 256, "
    "not adopted ([costs.md](costs.md)).",
    "predator_prey_beta_0.01": "PMIC-MADDPG with beta 0.01 instead of the paper's 0.1 on Predator-Prey 3, 5 seeds "
    "at 480k frames (2026-12-12, commit not recorded). Its aggregate is of its own runs alone: the MADDPG and "
    "beta-0.1 runs it was first set beside were those then in `predator_prey/runs/`, since replaced by the "
    "campaign (git history keeps them: `git show 8d499e7 --stat`); the nearest comparison, "
    "`predator_prey_480k/` above, was made later on other code, so the two are not set side by side here.",
    "n0_screen": "The screens that froze \"PMIC, no tuning\"'s weights (alpha = beta = 0.1 in the task reward's "
    "scale), seeds 100-101 at 500k frames on Predator-Prey 6 ([preregistration.md](preregistration.md), N0).",
    "qmix_pmic_screen": "The PMIC-QMIX screens that fixed P3's weights (alpha 0.1, beta 1), seeds 5-6 at 500k frames "
    "([preregistration.md](preregistration.md), P3's amendments).",
    "speed_paths": "Three seeds learning with and without the faster MINE forward and FastTanh ([costs.md](costs.md)).",
    "wildlife_rescue_calibration": "The MADDPG screens that calibrated Wildlife Rescue's free parameters "
    "([wildlife-rescue.md](wildlife-rescue.md#calibration)).",
    "wildlife_rescue_beta_screen": "The screens that chose Wildlife Rescue's beta 0.01 "
    "([wildlife-rescue.md](wildlife-rescue.md)).",
    "wildlife_rescue_bonus": "PMIC's bonus per joint behaviour on Wildlife Rescue "
    "([wildlife-rescue.md](wildlife-rescue.md)).",
    "wildlife_rescue_pmic_screen": "Short PMIC-MADDPG screens on Wildlife Rescue "
    "([wildlife-rescue.md](wildlife-rescue.md)).",
}

#: of :data:`OTHER_RESULTS`, those whose final table the page shows
TABLED = ("predator_prey_beta_0.01",)


def label(configuration: str, experiment: str | None = None) -> str:
    """A configuration by the method's name where it has one (:func:`reproduction.paper.method_name`), on
    ``experiment``'s example (PMIC-QMIX and QMIX on the QMIX example's runs)."""
    return method_name(configuration, experiment)


def arm_label(arm, task) -> str:
    """An N1 arm by its method's name, the reproduction's weights said as such."""
    return f"{arm.name} (the reproduction's weights)" if arm == task.reproduction else arm.name


def interval(row: dict, name: str, digits: int = 2) -> str:
    return (
        f"{float(row[name]):.{digits}f} [{float(row[name + '_ci_low']):.{digits}f}, "
        f"{float(row[name + '_ci_high']):.{digits}f}]"
    )


def verdict(rows: dict[str, dict], a: str, b: str, experiment: str | None = None) -> str:
    """Plain words on two configurations' final means and whether their 95 % intervals overlap."""
    if a not in rows or b not in rows:
        return ""
    ra, rb = rows[a], rows[b]
    ma, mb = float(ra["final_mean"]), float(rb["final_mean"])
    overlap_ = overlap(ra, rb)
    order = "higher" if ma > mb else "lower" if ma < mb else "equal"
    tail = (
        "the 95 % bootstrap intervals overlap, so this budget does not separate them"
        if overlap_
        else "the 95 % bootstrap intervals do not overlap"
    )
    return (
        f"{label(a, experiment)}'s final mean ({ma:.2f}) is {order} than {label(b, experiment)}'s ({mb:.2f}); {tail}."
    )


def gate_lines(folder: Path) -> list[str]:
    """P3's gate (docs/preregistration.md): each QMIX-alone run's final evaluation return against the random
    policy's, and whether every run beat it; nothing before the gate's runs finished."""
    summaries = [json.loads(path.read_text()) for path in sorted(folder.glob("runs/*/summary.json"))]
    if not summaries:
        return []
    pairs = ", ".join(f"{s['final_eval_return']:.2f} against {s['random_return']:.2f}" for s in summaries)
    passed = all(s["final_eval_return"] > s["random_return"] for s in summaries)
    return [
        f"The gate ({len(summaries)} QMIX-alone runs, `benchmarks/results/{folder.name}/`): final evaluation "
        f"return against the random policy's, per run: {pairs}. "
        + ("Every run beat it: the gate passed." if passed else "Not every run beat it: the gate failed."),
        "",
    ]


def preregistered_keys(folder_name: str, measure: str | None = None) -> list[str]:
    """The pre-registered comparisons (P1, P2, ...) whose runs are those of this results folder (with
    ``measure``, those of them whose entry names it among its secondary measures: ``"S2"``, ``"S5"``)."""
    return [
        entry.key
        for entry in PREREGISTERED
        if entry.a.folder == folder_name and (measure is None or measure in entry.secondary)
    ]


def seed_list(seeds) -> str:
    """Seeds in words, runs of consecutive ones as ranges.

    Examples:
        >>> seed_list([0, 1, 2, 3, 4, 7, 8, 9]), seed_list(["010", "011", "012"]), seed_list([3])
        ('0-4, 7-9', '010-012', '3')
    """
    items = sorted(seeds, key=int)
    width = len(str(items[0])) if items and isinstance(items[0], str) else 0
    groups: list[list[int]] = []
    for value in map(int, items):
        if groups and value == groups[-1][-1] + 1:
            groups[-1].append(value)
        else:
            groups.append([value])
    text = [f"{g[0]:0{width}d}" + (f"-{g[-1]:0{width}d}" if len(g) > 1 else "") for g in groups]
    return ", ".join(text)


def late_evaluation_lines(folder: Path, meta: dict) -> list[str]:
    """A second measure beside the final evaluation, for campaigns (``milestone_frames`` in
    ``experiment.json``): each run's mean over its evaluations in the last fifth of its frames,
    then the mean over seeds with a 95 % percentile-bootstrap interval (fixed seed), and
    whether PMIC-MADDPG's interval overlaps each other configuration's. It was added after the first
    campaign's final evaluations had been seen, and is labelled so on the page."""
    if "milestone_frames" not in meta or not (folder / "runs").is_dir():
        return []
    start = 0.8 * meta["frames_per_run"]
    means = late_fifth_means(folder, meta["frames_per_run"])
    if not means:
        return []
    rows = [
        f"| {label(configuration, folder.name)} | {late.runs} | {'-'.join(map(str, late.counts))} | "
        f"{late.mean:.2f} [{late.low:.2f}, {late.high:.2f}] |"
        for configuration, late in means.items()
    ]
    lines = [
        f"A second measure, chosen after this campaign's final evaluations were seen (so read it as post hoc): "
        f"each run's mean over its evaluations from {start:.0f} frames on (the last fifth), then the mean over "
        "seeds with a 95% percentile-bootstrap interval. A single evaluation is one point of the curves above, "
        "which swing between neighbouring points; the mean over several is steadier.",
        "",
        "| configuration | seeds | evaluations per run | mean of the last fifth's evaluations [95% CI] |",
        "|---|---|---|---|",
        *rows,
        "",
    ]
    pmic = means.get("pmic.enabled=True")
    others = [configuration for configuration in means if configuration != "pmic.enabled=True"]
    if pmic and others:
        clauses = [
            f"{label('pmic.enabled=True', folder.name)}'s and {label(other, folder.name)}'s intervals "
            f"{'do not overlap' if intervals_apart(pmic, means[other]) else 'overlap'}"
            for other in others
        ]
        lines += [f"On this measure {'; '.join(clauses)}.", ""]
    named, unnamed = (
        preregistered_keys(folder.name, "S2"),
        [key for key in preregistered_keys(folder.name) if key not in preregistered_keys(folder.name, "S2")],
    )
    if named:
        lines += [
            f"This is not the pre-registered S2 ({', '.join(named)}, above), though both are means of the "
            f"last fifth's evaluations: S2 takes the evaluations after {start:.0f} frames, this measure those "
            f"from {start:.0f} frames on, the one at {start:.0f} included, as the first campaign reported it. "
            "So the two give different numbers; S2 is the one fixed before its data.",
            "",
        ]
    elif unnamed:
        lines += [
            f"This is not the last fifth's row of {', '.join(unnamed)} (above, post hoc there too: their entry "
            f"names no such measure), though both are means of the last fifth's evaluations: that row takes the "
            f"evaluations after {start:.0f} frames, this measure those from {start:.0f} frames on, the one at "
            f"{start:.0f} included, as the first campaign reported it. So the two give different numbers.",
            "",
        ]
    return lines


def p_value(value: float) -> str:
    return f"{value:.3f}" if value >= 0.001 else f"{value:.1e}"


def mann_whitney_cell(p: float, post_hoc: bool) -> str:
    """The exact Mann-Whitney p, marked post hoc where no entry names it for this row (its S4 is on the final
    returns of the primary comparison only)."""
    return f"{p_value(p)} (post hoc)" if post_hoc else p_value(p)


def comparison_cells(result: Comparison, post_hoc_mann_whitney: bool) -> str:
    """A test row's cells after its label and seeds: the means, the difference and the p-values."""
    return (
        f"{result.mean_a} / {result.mean_b} | {result.bootstrap_a} / {result.bootstrap_b} | {result.difference} "
        f"| {result.difference_bootstrap} | {p_value(result.p_welch)} | {p_value(result.p_permutation)} "
        f"| {mann_whitney_cell(result.p_mann_whitney, post_hoc_mann_whitney)} |"
    )


def comparison_rows(
    entry: Entry, a: dict[int, dict], b: dict[int, dict], kind: str, seeds=None, post_hoc_mann_whitney: bool = True
) -> list[str]:
    """The table rows of one test: each arm's mean and the difference, t- and bootstrap intervals, p-values
    (the Mann-Whitney test's marked post hoc unless ``post_hoc_mann_whitney`` is False)."""
    xa = [a[seed]["final"] for seed in sorted(a) if seeds is None or seed in seeds]
    xb = [b[seed]["final"] for seed in sorted(b) if seeds is None or seed in seeds]
    result = compare(xa, xb)
    return [
        f"| {kind} | {entry.a.name} {result.n_a} / {entry.b.name} {result.n_b} | "
        + comparison_cells(result, post_hoc_mann_whitney)
    ]


def run_name(run: dict, configuration: str, experiment: str) -> str:
    """A run's configuration by its method's name: the experiment's configuration name (:func:`label`), else
    the run's own ``pmic.*`` overrides together (a configuration named by what sets it apart from the others
    of its folder: "PMIC, no tuning" beside the tie rule alone)."""
    name = label(configuration, experiment)
    if name != configuration:
        return name
    own = " ".join(sorted(f"{k}={v}" for k, v in run_overrides(run["dir"]).items() if k.startswith("pmic.")))
    return label(own, experiment) if own else name


def resume_parts(arms: list[tuple[str, list[Path]]]) -> tuple[str, str]:
    """Per arm (``[(name, its runs' folders)]``): how many resumed from compact state (and at which frames),
    and how many on other code, in words."""
    compact, forced = [], []
    for name, run_dirs in arms:
        counts = resume_counts(run_dirs)
        at = f" (at {', '.join(map(str, counts['compact_frames']))} frames)" if counts["compact"] else ""
        compact.append(f"{name} {counts['compact']} of {counts['runs']}{at}")
        forced.append(f"{name} {counts['forced']}")
    return ", ".join(compact), ", ".join(forced)


def resumes_per_arm(arms: list[tuple[str, list[Path]]], runs: str = "Runs") -> str:
    """The shared rule's count (docs/preregistration.md, "Runs"): per arm, the runs resumed from compact state
    and those resumed on other code, as a sentence about ``runs``."""
    compact, forced = resume_parts(arms)
    return (
        f"{runs} resumed from compact state (main replay refilled, see docs/reproducing.md), per arm: {compact}; "
        f"on other code (`--force-resume`): {forced}."
    )


def campaign_line(folder: Path) -> str | None:
    """How far an experiment's campaign has got (``benchmarks/reproduce.py`` writes it into
    ``experiment.json``): runs finished of those planned, the frames every run has reached,
    and the resumes the finished runs went through. ``None`` for an experiment run before campaigns."""
    path = folder / "experiment.json"
    meta = json.loads(path.read_text()) if path.exists() else {}
    if "runs_planned" not in meta:
        return None
    done = list(meta["frames_done"].values())
    arms: dict[str, list[Path]] = {}
    if list(folder.glob("runs/*/summary.json")):
        for configuration, members in collect(folder / "runs").items():
            for run in members:
                arms.setdefault(run_name(run, configuration, folder.name), []).append(run["dir"])
    resumed = f" {resumes_per_arm(list(arms.items()), 'Finished runs')}" if arms else " No run has finished yet."
    state = "finished" if meta["runs_finished"] == meta["runs_planned"] else "under way"
    invocations = meta.get("invocations", [])
    unended = sum(item.get("stopped") == NO_END_RECORDED for item in invocations)
    killed = (
        f" ({unended} without a recorded end: killed from outside, or still running; a killed one's last "
        f"segment is lost)"
        if unended
        else ""
    )
    return (
        f"- Campaign {state}: {meta['runs_finished']} of {meta['runs_planned']} runs finished at "
        f"{meta['frames_per_run']} frames; every run at {min(done) if done else 0} frames or more (milestones "
        f"every {meta['milestone_frames']}), over {len(invocations)} invocation(s) of "
        f"`benchmarks/reproduce.py`{killed}.{resumed}"
    )


def shaping_table(rows: list[tuple], experiment: str | None = None) -> list[str]:
    if not rows:
        return []

    def cell(value):
        return "n/a" if value is None else f"{value:.2f}"

    named = preregistered_keys(experiment, "S5") if experiment else []
    split = (
        f"named by {', '.join(named)}'s S5, secondary (its table above gives them per arm, from the runs that "
        "logged them); n/a here where not every run counted logged them"
        if named
        else "a post hoc split, added after the runs"
    )
    return [
        "The reward's two parts over the last fifth of training, mean over seeds: PMIC's bonus (its mean on "
        "the sampled batches, per step, times the episode length) and the training return per episode "
        "(from each run's `train/pmic_bonus.csv` and `train/return.csv`); the bonus's two terms on the same "
        "batches, alpha x MINE and -beta x CLUB per episode (`train/pmic_bonus_mine_per_episode`, "
        f"`train/pmic_bonus_club_per_episode`; {split}); and the estimators "
        "beside them: CLUB's mean log-variance and "
        "the two estimates per sample on their own buffers (`train/club_log_var`, `train/mi_mine` on D+, "
        "`train/mi_club` on D-; n/a: runs made before these were logged):",
        "",
        "| configuration | seeds | PMIC bonus per episode | MINE's term | CLUB's term | training return | "
        "CLUB log-variance | MINE (D+) | CLUB (D-) |",
        "|---|---|---|---|---|---|---|---|---|",
        *(
            f"| {label(c, experiment)} | {n} | {bonus:.2f} | {cell(mine_term)} | {cell(club_term)} | {ret:.2f} | "
            f"{cell(lv)} | {cell(mine)} | {cell(club)} |"
            for c, n, bonus, ret, lv, mine, club, mine_term, club_term in rows
        ),
        "",
        *mine_term_lines(rows, experiment),
    ]


def mine_term_lines(rows: list[tuple], experiment: str | None) -> list[str]:
    """A note on the configurations whose MINE term lowers the reward although MINE's estimate on D+ is positive."""
    negative = [
        configuration
        for configuration, _, _, _, _, mine, _, mine_term, _ in rows
        if mine_term is not None and mine_term < 0 and mine is not None and mine > 0
    ]
    if not negative:
        return []
    names = ", ".join(label(configuration, experiment) for configuration in negative)
    named = preregistered_keys(experiment, "S5") if experiment else []
    when = f"{', '.join(named)}'s S5 named the terms" if named else "post hoc: the terms were split after the runs"
    return [
        f"MINE's term lowers the reward here ({names}): on the sampled batches MINE's per-sample estimate is "
        "below zero (its JSD bound is unbounded below), while on D+, where it trains, it is positive; the "
        f"batches' state-action pairs score as unlike D+'s ({when}).",
        "",
    ]


def seeds_of(meta: dict) -> str:
    """The campaign's seeds, and each set added to it later (``--add-seeds``) with its date."""
    added = "".join(f", then {item['seeds']} (added {item['added'][:10]})" for item in meta.get("added_seeds", []))
    return f"{meta['seeds']}{added}"


def commands_line(name: str, meta: dict) -> str:
    """The command that made an experiment's runs or, where its invocations trained different
    groups (``--groups``), the command of each, rebuilt from ``experiment.json``."""
    extra = f" --extra {' '.join(meta['extra'])}" if meta.get("extra") else ""
    # commands recorded before experiment.json's commands carried --extra get it from "extra"
    meta = {**meta, "commands": [c if "--extra" in c or not extra else c + extra for c in meta.get("commands", [])]}
    group_sets: list[list[str]] = []
    for invocation in meta.get("invocations", []):
        if invocation.get("groups") and invocation["groups"] not in group_sets:
            group_sets.append(invocation["groups"])
    if len(group_sets) <= 1:
        if len(meta["commands"]) > 1:  # seeds added later (--add-seeds): each command as recorded
            return f"- Commands: {', then '.join(f'`{command}`' for command in meta['commands'])}"
        return f"- Command: `{meta['commands'][0]}`"
    milestone = f" --milestone {meta['milestone_frames']}" if meta.get("milestone_frames") else ""
    commands = [
        f"`python benchmarks/reproduce.py {name} --seeds {meta['seeds']} --frames {meta['frames_per_run']}"
        f"{milestone} --groups {','.join(groups)}{extra}`"
        for groups in group_sets
    ]
    return f"- Commands, one per group of runs: {', then '.join(commands)}"


def commits_of(meta: dict) -> str:
    """The commit an experiment's runs were made at or, where its invocations were at several,
    each commit with the groups it trained (from ``experiment.json``'s ``invocations``)."""
    groups_of: dict[str, list[str]] = {}
    for invocation in meta.get("invocations", []):
        groups = groups_of.setdefault(invocation.get("commit") or "not recorded", [])
        groups += [group for group in invocation.get("groups", []) if group not in groups]
    if len(groups_of) <= 1:
        return f"commit {meta.get('commit', 'not recorded')}"
    return "commits " + ", ".join(f"{commit[:7]} ({', '.join(groups)})" for commit, groups in groups_of.items())


def pmic_weights(folder: Path) -> str:
    """``alpha`` and ``beta`` of an experiment's first PMIC run that overrides neither (``""`` without one)."""
    for run in sorted((folder / "runs").glob("*")):
        config = run_config(run)
        overrides = (
            (run / ".hydra" / "overrides.yaml").read_text() if (run / ".hydra" / "overrides.yaml").exists() else ""
        )
        if config is None or not config.pmic.get("enabled") or "pmic.alpha" in overrides or "pmic.beta" in overrides:
            continue
        return f"PMIC alpha {config.pmic.alpha}, beta {config.pmic.beta}"
    return ""


def defaults_line(folder: Path, meta: dict) -> str:
    """Which estimator and exploration defaults an experiment's runs had (read from a run's config;
    runs made before an option existed had its old behaviour)."""
    from omegaconf import OmegaConf

    config = first_config(folder)
    if config is None or OmegaConf.select(config, "exploration") is None:
        return ""
    bound = OmegaConf.select(config, "pmic.club.log_var_bound", default=None)
    embeddings = OmegaConf.select(config, "pmic.mine.activate_embeddings", default=None)
    explore = config.exploration
    if OmegaConf.select(config, "exploration.noise", default="gaussian") == "ou":
        noise = (
            f"OU noise (theta {explore.ou_theta}, sigma {explore.ou_sigma}) scaled {explore.ou_scale_init} -> "
            f"{explore.ou_scale_end} over {explore.annealing_frames} frames"
        )
    else:
        noise = f"Gaussian noise {explore.sigma_init} -> {explore.sigma_end} over {explore.annealing_frames} frames"
    if bound is None:  # made before the estimator-scale options existed: the old behaviour
        made, bound, embeddings = "the old defaults, before the estimator-scale fixes", 5.0, False
    else:
        made = "the defaults of their commit"
    weights = pmic_weights(folder)
    return (
        f"- Settings ({made}; {commits_of(meta)}): {weights + ', ' if weights else ''}CLUB log-variance in "
        f"(-{bound}, {bound}), MINE embeddings {'post-activation' if embeddings else 'linear'}, "
        f"{noise}, tau {config.train.tau}."
    )


def authors_scale_table(folder: Path, experiment: str = "predator_prey") -> list[str]:
    """Our PMIC bonus per episode and CLUB per sample against the authors' code's at the same frames
    (:data:`AUTHORS_CLUB`), like with like: both CLUBs are the mean per sample on the batch the update
    sampled (ours from CLUB's term of the bonus, :func:`~reproduction.results_data.batch_club`), each run's
    value that of its batch nearest to the frames (within one collector batch)."""
    figures, predators, source = AUTHORS_CLUB[experiment]
    configs = {run: run_config(run) for run in sorted((folder / "runs").glob("*"))}
    runs = [
        run
        for run, config in configs.items()
        if config is not None
        and config.pmic.enabled
        and (run / "logs/maddpg_pmic/scalars/train/pmic_bonus_per_episode.csv").exists()
    ]
    if not runs:
        return []
    first = configs[runs[0]]
    beta, steps, batch = first.pmic.beta, first.env.max_steps, first.collector.frames_per_batch
    logged = [run for run in runs if club_term_source(run) is not None]
    which = (
        f"the {len(logged)} of them whose CLUB it can be read from (runs {seed_list([run.name for run in logged])})"
        if logged and len(logged) < len(runs)
        else "each of them"
        if logged
        else "none of them (no run logged CLUB's term with weights in nats)"
    )
    lines = [
        f"PMIC's bonus on the authors' scale. The authors' code on its own predator-prey with {predators} predators "
        + (f"(seed 1, `benchmarks/results/{source}`)" if source else "(seed 1)")
        + ": mean CLUB per sample on the sampled batches; their bonus per episode about "
        f"-beta x {steps} x CLUB (beta = {beta}). Ours, mean [min, max] over the {len(runs)} PMIC runs, each run's "
        f"value on the batch it sampled nearest to those frames (within {batch}): the bonus per episode "
        "(`train/pmic_bonus_per_episode`), and CLUB per sample on that batch, the authors' measure, from "
        f"{which}. The rule: CLUB's term of the bonus is -beta x CLUB per sample, its mean on the batch times "
        f"the episode length logged (`train/pmic_bonus_club_per_episode`), so CLUB's mean per sample there is "
        "-term / (beta x episode length), where the weights are in nats (`pmic.weights=nats`: elsewhere the term "
        "is divided by running scales, and the cell is n/a). The per-sample quantiles of newer runs "
        "(`train/club_batch_q50`, ...) are not used: the authors' figure is a mean. n/a: no run logged the term "
        "near those frames. Target: our bonus at most twice theirs.",
        "",
        "| frames | authors' CLUB / sample | authors' bonus / episode | our CLUB / sample (sampled batch) | "
        "our bonus / episode | ratio | within 2x |",
        "|---|---|---|---|---|---|---|",
    ]
    for frames, club in figures.items():
        theirs = -beta * steps * club
        scalars = [run / "logs/maddpg_pmic/scalars/train" for run in runs]
        ours = [v for v in (nearest(s / "pmic_bonus_per_episode.csv", frames, batch) for s in scalars) if v is not None]
        our_club = [v for v in (batch_club(run, frames, batch) for run in runs) if v is not None]
        if not ours:
            continue
        mean = sum(ours) / len(ours)
        club_cell = (
            f"{sum(our_club) / len(our_club):.2f} [{min(our_club):.2f}, {max(our_club):.2f}]" if our_club else "n/a"
        )
        ratio = mean / theirs
        lines.append(
            f"| {frames} | {club:.2f} | {theirs:.2f} | {club_cell} | {mean:.2f} [{min(ours):.2f}, "
            f"{max(ours):.2f}] | {ratio:.2f} | {'yes' if abs(ratio) <= 2 else 'no'} |"
        )
    return lines + [""]


def random_by_configuration(folder: Path) -> str:
    """Where an experiment's configurations measured different random-policy means, each one's, in
    words (``""`` otherwise): each run draws its own random actions, after its own construction."""
    means = {}
    for config, members in collect(folder / "runs").items():
        mean = mean_random_return([run["summary"] for run in members])
        if mean is not None:
            means[label(config, folder.name)] = mean
    if len({f"{value:.2f}" for value in means.values()}) <= 1:
        return ""
    each = ", ".join(f"{name} {value:.2f}" for name, value in means.items())
    return f" (per configuration: {each}; each run draws its own random actions)"


class ResultsPage:
    """docs/RESULTS.md as written from the results folder ``results`` to the file ``out`` (its links to the
    curves are relative to ``out``'s folder).

    Args:
        results (Path): the results folder (``benchmarks/results/``), one folder per experiment.
        out (Path): where the page goes (``docs/RESULTS.md``).
    """

    def __init__(self, results: Path, out: Path) -> None:
        self.results = Path(results)
        self.out = Path(out)

    def earlier_sweep_section(
        self, name: str, heading: str, also: str = "", made: str | None = None, before: str = "the campaign"
    ) -> list[str]:
        """The section of an earlier sweep (:data:`EARLIER`) kept beside the campaign that replaced it,
        or nothing where its folder holds no aggregate. ``made`` says how its runs differ (the 480k
        sweeps' by default), ``also`` ends its note, ``before`` names what replaced it."""
        if not (self.results / name / "final.csv").exists():
            return []
        frames = json.loads((self.results / name / "experiment.json").read_text())["frames_per_run"]
        if made is None:
            made = "with 32 vectorised envs, glibc's malloc defaults and MINE's plain tensor path"
        return self.experiment_section(
            name,
            f"{heading}: the {frames // 1000}k-frame sweep before {before}",
            f"These runs were made before {before} above, {made} (settings line above); "
            f"`benchmarks/results/{name}/` keeps them{also}.",
            shaping_rows(self.results, name),
        )

    def preregistered_section(self) -> list[str]:
        """Each pre-registered comparison: its verdict by the test fixed before its runs, or how far its runs are;
        with every p-value labelled primary, secondary or post hoc."""
        named_families = "; ".join(f"the {family}: {', '.join(keys)}" for family, keys in families().items())
        lines = [
            "## Pre-registered comparisons",
            "",
            f"Fixed before their runs in [preregistration.md](preregistration.md) (entries added in commit "
            f"{entry_commit(ROOT)}; each verdict names the commit of its entry and of each amendment). Per-seed "
            "value: the final evaluation return; test: two-sided Welch at 0.05 with the exact permutation test "
            f"beside it; Holm's correction within each family of primary comparisons ({named_families}), an "
            "unfinished one entering its family at p = 1. Intervals: t-based beside percentile-bootstrap (10,000 "
            "resamples, seed 0). The exact Mann-Whitney test (the permutation test of the mid-ranks, ties "
            "included) is S4 where an entry names it, on the primary comparison's final returns; elsewhere it is "
            "post hoc, and marked so. A comparison gets a verdict only once every run it planned has finished.",
            "",
        ]
        # each arm's runs read once
        read = {
            entry.key: (arm_runs(self.results, entry.a), arm_runs(self.results, entry.b)) for entry in PREREGISTERED
        }
        finished = finished_comparisons(read)
        adjusted = holm_adjusted_welch(finished)
        for entry in PREREGISTERED:
            (a, planned_a), (b, planned_b) = read[entry.key]
            lines += [f"### {entry.key}. {entry.title} ({'primary' if entry.primary else 'secondary'})", ""]
            if entry.key == "P3":
                lines += gate_lines(self.results / "qmix_gate")
            if entry.key not in finished:
                lines += [
                    f"Not finished: {len(a)} of {planned_a} {entry.a.name} runs and {len(b)} of {planned_b} "
                    f"{entry.b.name} runs done"
                    + (" (none planned yet)" if not (planned_a and planned_b) else "")
                    + ". No verdict yet.",
                    *self.commit_lines(entry),
                    "",
                ]
            else:
                xa, xb = ([v["final"] for v in side.values()] for side in (a, b))
                result = compare(xa, xb)
                p_used = adjusted[entry.key] if entry.primary else result.p_welch
                what = (
                    f"Holm-adjusted Welch p {p_value(p_used)} in its family, the {entry.family} "
                    f"({', '.join(families()[entry.family])})"
                    if entry.primary
                    else f"Welch p {p_value(p_used)} (secondary, unadjusted)"
                )
                disagree = (result.p_permutation < 0.05) != (result.p_welch < 0.05)
                lines += [
                    f"**Verdict: {said(result, p_used)}** ({what}; difference {result.difference}).",
                    *(["The exact permutation test's p lies on the other side of 0.05 from the Welch test's."]
                      if disagree else []),
                    *self.reused_seeds_lines(entry, a, b, finished),
                    *self.commit_lines(entry),
                    "",
                ]  # fmt: skip
            if a and b:
                arms = [(entry.a.name, [run["dir"] for run in a.values()]),
                        (entry.b.name, [run["dir"] for run in b.values()])]  # fmt: skip
                lines += [resumes_per_arm(arms), ""]
                lines += TEST_HEADER
                done = entry.key in finished
                label_ = "primary" if done and entry.primary else "secondary"
                if not done:
                    label_ = "post hoc (interim: runs seen before or while the comparison runs)"
                # the Mann-Whitney p is S4 on the primary comparison's row only; a row that is post hoc says so itself
                lines += comparison_rows(
                    entry, a, b, label_, post_hoc_mann_whitney=done and not (entry.primary and "S4" in entry.secondary)
                )
                fresh = entry.fresh_seeds
                if (
                    fresh
                    and done
                    and "S1" in entry.secondary
                    and min(len(set(a) & set(fresh)), len(set(b) & set(fresh))) >= 2
                ):
                    lines += comparison_rows(entry, a, b, "secondary (S1: the new seeds alone)", seeds=fresh)
                if done and "pooled" in entry.secondary and entry.pooled_with in finished:
                    (pa, _), (pb, _) = read[entry.pooled_with]
                    pooled_a, pooled_b = {**pa, **a}, {**pb, **b}
                    lines += comparison_rows(
                        entry,
                        pooled_a,
                        pooled_b,
                        f"secondary (pooled: {entry.pooled_with}'s seeds {seed_list(pa)} and these, "
                        f"seeds {seed_list(pooled_a)})",
                    )
                common = sorted(set(a) & set(b))
                late_a, late_b = [a[s]["late"] for s in sorted(a)], [b[s]["late"] for s in sorted(b)]
                if len(common) >= 2 and all(side[seed]["late"] is not None for side in (a, b) for seed in side):
                    late = compare(late_a, late_b)
                    if not done:
                        kind, post_hoc = "post hoc (S2, interim)", False
                    elif "S2" in entry.secondary:
                        kind, post_hoc = "secondary (S2)", True
                    else:
                        kind, post_hoc = "post hoc (not in the entry)", False
                    lines.append(
                        f"| {kind}: mean of the last fifth's evaluations | {late.n_a} / {late.n_b} | "
                        + comparison_cells(late, post_hoc)
                    )
                lines.append("")
                if done and "S5" in entry.secondary:
                    lines += self.s5_lines(entry, a, b)
        return lines

    def commit_lines(self, entry: Entry) -> list[str]:
        """The commit that added the entry to docs/preregistration.md and each amendment's (from git)."""
        commit, amendments = entry_commits(ROOT, entry.heading)
        whose = "" if entry.heading == f"## {entry.key}." else f" (`{entry.heading}`)"
        if commit is None:
            return [f"Its entry{whose} is not yet in docs/preregistration.md as committed."]
        listed = ", ".join(f"{sha} ({date})" for date, sha in amendments) if amendments else "none"
        return [f"Entry{whose}: commit {commit}; amendments: {listed}."]

    def reused_seeds_lines(self, entry: Entry, a: dict, b: dict, finished: dict) -> list[str]:
        """Beside a verdict on seeds partly reused (``fresh_seeds``): which were reused, and the verdict's test
        on the fresh seeds alone, that p in the comparison's place in its family's Holm correction."""
        fresh = entry.fresh_seeds
        if not fresh or not entry.primary:
            return []
        reused = sorted((set(a) | set(b)) - set(fresh))
        xa = [a[seed]["final"] for seed in sorted(a) if seed in fresh]
        xb = [b[seed]["final"] for seed in sorted(b) if seed in fresh]
        if not reused or min(len(xa), len(xb)) < 2:
            return []
        alone = compare(xa, xb)
        replaced = holm_adjusted_welch(finished, {entry.key: alone.p_welch})[entry.key]
        return [
            f"Caveat: seeds {seed_list(reused)} were reused after their result had been seen, as the entry "
            f"declared. On the {alone.n_a if alone.n_a == alone.n_b else f'{alone.n_a} / {alone.n_b}'} new seeds "
            f"alone ({seed_list(sorted((set(a) | set(b)) & set(fresh)))}, S1) the difference is "
            f"{alone.difference.estimate:.2f}, Welch p {p_value(alone.p_welch)}; with that p in {entry.key}'s "
            f"place, Holm over the {entry.family} ({', '.join(families()[entry.family])}) gives "
            f"{p_value(replaced)}."
        ]

    def s5_lines(self, entry: Entry, a: dict, b: dict) -> list[str]:
        """S5 of the entry: per arm, the training return, PMIC's bonus and its two terms per episode over the last
        fifth of training (:func:`~reproduction.results_data.arm_shaping`)."""
        rows = []
        for arm, runs in ((entry.a, a), (entry.b, b)):
            shaping = arm_shaping([runs[seed]["dir"] for seed in sorted(runs)])
            if shaping is None:
                continue

            def cell(value, pmic=shaping["bonus"] is not None):
                return "-" if not pmic else "n/a" if value is None else f"{value:.2f}"

            term_runs = shaping["term_runs"]
            which = (
                "-"
                if shaping["bonus"] is None
                else "none"
                if not term_runs
                else f"all {len(term_runs)}"
                if len(term_runs) == shaping["seeds"]
                else f"{len(term_runs)} of {shaping['seeds']}: runs {seed_list([name for name, _ in term_runs])} "
                f"(seeds {seed_list([seed for _, seed in term_runs])})"
            )
            bonus = "none (PMIC off)" if shaping["bonus"] is None else f"{shaping['bonus']:.2f}"
            rows.append(
                f"| {arm.name} | {shaping['seeds']} | {shaping['return']:.2f} | {bonus} | "
                f"{cell(shaping['mine_term'])} | {cell(shaping['club_term'])} | {which} |"
            )
        if not rows:
            return []
        return [
            f"Secondary (S5), descriptive: per arm, over the last fifth of training, mean over the arm's runs: the "
            "training return per episode, PMIC's bonus per episode (its mean on the sampled batches, per step, "
            "times the episode length) and its terms alpha x MINE and -beta x CLUB per episode on the same batches "
            f"(`benchmarks/results/{entry.a.folder}/runs/*/logs/*/scalars/train/`). The terms come from the runs "
            "that logged them (the last column), the return and the bonus from every run.",
            "",
            "| arm | seeds | training return | PMIC bonus per episode | MINE's term | CLUB's term | runs with the "
            "terms |",
            "|---|---|---|---|---|---|---|",
            *rows,
            "",
        ]

    def no_tuning_section(self) -> list[str]:
        """N1 (docs/preregistration.md): "PMIC, no tuning" not worse than the reproduction's weights (NI) and
        better than MADDPG (SUP) on three tasks, Holm over the six once every run has finished; the decision
        rule's outcome; beside it, the tie rule alone on Wildlife Rescue (secondary, unadjusted)."""
        lines = [
            '## N1. "PMIC, no tuning" against the reproduction\'s weights and against MADDPG',
            "",
            "Fixed before its runs in [preregistration.md](preregistration.md), N1. Per-seed value: the final "
            "evaluation return, seeds 0-4 per arm; the reproduction's weights and MADDPG are the task campaigns' "
            "committed runs. NI: one-sided Welch test of \"no tuning is not worse than the reproduction's weights "
            'by more than the margin"; SUP: the two-sided Welch test against MADDPG, the exact permutation test '
            'beside it; Holm\'s correction over the six. The decision rule: "no tuning" becomes the recommended '
            "setting for a new task only if NI holds on all three tasks and SUP, with a positive difference, on at "
            "least one.",
            "",
        ]
        finals, waiting, resumed = {}, [], []
        for task in NO_TUNING_TASKS:
            arms = (task.no_tuning, task.reproduction, task.maddpg)
            sides = [arm_runs(self.results, arm) for arm in arms]
            if any(runs for runs, _ in sides):
                per_arm = [(arm_label(arm, task), [run["dir"] for run in runs.values()])
                           for arm, (runs, _) in zip(arms, sides)]  # fmt: skip
                compact, forced = resume_parts(per_arm)
                resumed.append((f"{task.task}: {compact}", f"{task.task}: {forced}"))
            if all(planned and len(runs) == planned for runs, planned in sides):
                finals[task.task] = tuple([runs[seed]["final"] for seed in sorted(runs)] for runs, _ in sides)
            else:
                done = ", ".join(f"{len(runs)} of {planned} {arm.name}" for (runs, planned), arm in zip(sides, arms))
                waiting.append(f"{task.task}: {done}")
        if waiting:
            lines += ["Not finished (runs done of those planned): " + "; ".join(waiting) + ". No verdict yet.", ""]
        tests = no_tuning_tests(finals)
        if tests:
            adjusted = tests[0].p_holm is not None
            lines += [
                "| test | task | seeds | mean [95% t-interval]: no tuning / the other | difference [95% Welch "
                "t-interval] | difference [95% bootstrap] | p (NI one-sided, SUP two-sided) | exact permutation p | "
                "Holm-adjusted p | holds |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            for test in tests:
                other = "the reproduction's weights" if test.kind == "NI" else "MADDPG"
                claim = (
                    f"NI (margin {test.task.margin:g}) against {other}" if test.kind == "NI" else f"SUP against {other}"
                )
                result = test.result
                lines.append(
                    f"| {claim} | {test.task.task} | {result.n_a} / {result.n_b} | {result.mean_a} / {result.mean_b} | "
                    f"{result.difference} | {result.difference_bootstrap} | {p_value(test.p)} | "
                    + (f"{p_value(result.p_permutation)} | " if test.kind == "SUP" else "(SUP only) | ")
                    + (f"{p_value(test.p_holm)} | {'yes' if test.holds else 'no'} |" if test.p_holm is not None
                       else "not yet (interim: unadjusted) | not yet |")
                )  # fmt: skip
            lines.append("")
            if adjusted:
                ni = all(test.holds for test in tests if test.kind == "NI")
                sup = [test.task.task for test in tests if test.kind == "SUP" and test.holds]
                outcome = (
                    '"PMIC, no tuning" becomes the plugin\'s recommended setting for a new task'
                    if ni and sup
                    else '"PMIC, no tuning" stays an option'
                )
                commit, amendments = entry_commits(ROOT, "## N1.")
                listed = ", ".join(f"{sha} ({date})" for date, sha in amendments) if amendments else "none"
                lines += [
                    f"**Verdict: {outcome}** (NI {'holds' if ni else 'is not shown'} on all three tasks; SUP holds on "
                    + (", ".join(sup) if sup else "none")
                    + ").",
                    f"Entry: commit {commit}; amendments: {listed}." if commit else "",
                    "",
                ]
        if resumed:
            lines += [
                "Runs resumed from compact state (main replay refilled, see docs/reproducing.md; the shared rule "
                "counts them per arm): "
                + "; ".join(compact for compact, _ in resumed)
                + ". On other code (`--force-resume`): "
                + "; ".join(forced for _, forced in resumed)
                + ".",
                "",
            ]
        lines += self.no_tuning_shaping_lines()
        lines += self.no_tuning_wildlife_lines()
        (ties, ties_planned), (reproduction, planned) = (arm_runs(self.results, arm) for arm in TIES_ALONE)
        if ties_planned and len(ties) == ties_planned and planned and len(reproduction) == planned:
            entry = Entry("T", "the tie rule alone", TIES_ALONE[0], TIES_ALONE[1], primary=False)
            lines += [
                "Beside N1, secondary (unadjusted): the tie rule alone on Wildlife Rescue "
                "(`pmic.positive_ties=replace_oldest`, the reproduction's weights otherwise) against the "
                "reproduction's weights.",
                "",
                *TEST_HEADER,
                *comparison_rows(entry, ties, reproduction, "secondary"),
                "",
                resumes_per_arm(
                    [
                        (arm.name, [run["dir"] for run in side.values()])
                        for arm, side in zip(TIES_ALONE, (ties, reproduction))
                    ]
                ),
                "",
            ]
        return lines

    def no_tuning_shaping_lines(self) -> list[str]:
        """N1's secondary measure: per task and PMIC arm, the bonus per episode against the training return over
        the last fifth of training (:func:`shaping_means` over the arm's finished runs); on Wildlife Rescue the
        tie rule alone beside them."""
        rows = []
        for task in NO_TUNING_TASKS:
            arms = (task.no_tuning, task.reproduction)
            for arm in arms + ((TIES_ALONE[0],) if task.no_tuning.folder == TIES_ALONE[0].folder else ()):
                runs, _ = arm_runs(self.results, arm)
                means = shaping_means([run["dir"] for _, run in sorted(runs.items())])
                if means is None:
                    continue
                cells = {key: "n/a" if value is None else f"{value:.2f}" for key, value in means.items()}
                bonus, ret = means["bonus"], means["return"]
                share = f"{100 * abs(bonus) / abs(ret):.0f} %" if ret else "n/a"
                rows.append(
                    f"| {task.task} | {arm_label(arm, task)} | {means['seeds']} | {cells['bonus']} | "
                    f"{cells['mine_term']} | {cells['club_term']} | {cells['return']} | {share} |"
                )
        if not rows:
            return []
        return [
            "Secondary, descriptive (the entry's secondary measure): the reward's two parts over the last fifth of "
            "training, mean over each arm's finished runs: PMIC's bonus per episode (its mean on the sampled "
            "batches, per step, times the episode length), the training return per episode and the bonus's size "
            "against the return's; beside them, post hoc (not in the entry), the bonus's terms alpha x MINE and "
            "-beta x CLUB, and on Wildlife Rescue the tie rule alone's row.",
            "",
            "| task | arm | seeds | PMIC bonus per episode | MINE's term | CLUB's term | training return | "
            "bonus / return |",
            "|---|---|---|---|---|---|---|---|",
            *rows,
            "",
        ]

    def no_tuning_wildlife_lines(self) -> list[str]:
        """N1's secondary measures on Wildlife Rescue, once a no-tuning or tie-rule run has finished: per arm, the
        joint behaviours of its runs' final evaluation episodes, and what D+ held by fifths of training
        (:meth:`positive_buffer_lines`) in the no-tuning and tie-rule runs."""
        positive = self.positive_buffer_lines("no_tuning_wildlife_rescue")
        if not positive:  # no no-tuning or tie-rule run has finished: nothing of N1's own to set beside the others
            return []
        task = next(task for task in NO_TUNING_TASKS if task.no_tuning.folder == "no_tuning_wildlife_rescue")
        behaviours = ("tiger_tiger", "deer_deer", "cat_cat", "other")
        rows = []
        for arm in (task.no_tuning, TIES_ALONE[0], task.reproduction, task.maddpg):
            runs, _ = arm_runs(self.results, arm)
            summaries = [json.loads((run["dir"] / "summary.json").read_text()) for _, run in sorted(runs.items())]
            if not summaries:
                continue
            cells = []
            for behaviour in behaviours:
                values = [summary.get(f"final_eval_{behaviour}") for summary in summaries]
                known = [float(value) for value in values if value is not None]
                cells.append(f"{sum(known) / len(known):.2f} [{min(known):.2f}, {max(known):.2f}]" if known else "n/a")
            rows.append(f"| {arm_label(arm, task)} | {len(summaries)} | " + " | ".join(cells) + " |")
        lines = []
        if rows:
            lines += [
                "Secondary, descriptive, on Wildlife Rescue: the joint behaviours of each run's final evaluation "
                "episodes (the fraction that ended tiger/tiger, deer/deer, cat/cat or otherwise), mean over the "
                "arm's finished runs [lowest, highest run]; MADDPG and the reproduction's weights from "
                "`wildlife_rescue`, seeds 0-4.",
                "",
                "| arm | seeds | tiger/tiger | deer/deer | cat/cat | other |",
                "|---|---|---|---|---|---|",
                *rows,
                "",
            ]
        return lines + positive

    def positive_buffer_lines(self, name: str) -> list[str]:
        """What D+ held over each PMIC run of ``name``: its lowest, mean and highest return at the end of each
        fifth of training (the routing logs' last value in that fifth), and the frame from which its lowest
        and highest return were the same until the end (D+ frozen on one return)."""
        folder = self.results / name
        meta_file = folder / "experiment.json"
        if not meta_file.exists():
            return []
        frames = json.loads(meta_file.read_text())["frames_per_run"]
        fifths = [frames * k // 5 for k in range(1, 6)]
        rows, frozen = [], []
        for run in sorted(folder.glob("runs/*")):
            routing = next(run.glob("logs/*/scalars/pmic"), None)
            kinds = ("min", "mean", "max")
            if routing is None or not all((routing / f"positive_{kind}_return.csv").exists() for kind in kinds):
                continue
            overrides = run_overrides(run)
            low, mean, high = (curve(routing / f"positive_{kind}_return.csv") for kind in kinds)
            cells = []
            for end in fifths:
                at = [i for i, (step, _) in enumerate(low) if step <= end]
                cells.append(f"{low[at[-1]][1]:g} / {mean[at[-1]][1]:.1f} / {high[at[-1]][1]:g}" if at else "empty")
            same_from = None
            for (step, lowest), (_, highest) in zip(reversed(low), reversed(high)):
                if lowest != highest:
                    break
                same_from = (step, lowest)
            configuration = " ".join(sorted(f"{k}={v}" for k, v in overrides.items() if k.startswith("pmic.")))
            method = label(configuration)
            rows.append(f"| {method} | {overrides.get('seed')} | " + " | ".join(cells) + " |")
            if same_from is not None and same_from[0] < frames:
                frozen.append((method, overrides.get("seed"), *same_from))
        if not rows:
            return []
        lines = [
            "What D+ held in each PMIC run (from the routing logs, `runs/*/logs/*/scalars/pmic/`): its lowest / mean / "
            "highest episode return at the end of each fifth of training.",
            "",
            "| method | seed | " + " | ".join(f"{end / 1000:g}k" for end in fifths) + " |",
            "|" + "---|" * (len(fifths) + 2),
            *rows,
            "",
        ]
        for method in dict.fromkeys(item[0] for item in frozen):
            of_method = [item for item in frozen if item[0] == method]
            runs_of_method = sum(f"| {method} |" in row for row in rows)
            detail = "; ".join(
                f"seed {seed}: {value:g} from {step / 1000:.1f}k frames" for _, seed, step, value in of_method
            )
            lines += [
                f"In {len(of_method)} of the {runs_of_method} {method} runs, D+'s lowest and highest return were "
                f"the same from some point until the end ({detail}): from then on D+ held episodes of that one "
                f"return, and MINE was trained to raise I(s;u) on that behaviour alone"
                + (WILDLIFE_RETURNS if name.startswith("wildlife") else "."),
                "",
            ]
        return lines

    def other_results_section(self) -> list[str]:
        """Every committed results folder that has no section of its own: what it is and where it is read."""
        shown = {*EXPERIMENTS, *EARLIER, "ablations_cooperative_navigation_480k"}
        lines = ["## Other committed results", ""]
        for folder in sorted(path for path in self.results.iterdir() if path.is_dir() and path.name not in shown):
            meta_file = folder / "experiment.json"
            title = json.loads(meta_file.read_text()).get("title") if meta_file.exists() else None
            what = OTHER_RESULTS.get(folder.name) or (f"{title}." if title else "No description recorded.")
            lines.append(f"- `benchmarks/results/{folder.name}/`: {what}")
            final = folder / "final.md"
            if (folder.name not in OTHER_RESULTS or folder.name in TABLED) and final.exists():
                lines += ["", *("  " + line for line in final.read_text().strip().splitlines()), ""]
        return lines + [""]

    def halfcheetah_budget_lines(self, runs_per_method: int = 5, frames: int = 1_000_000) -> list[str]:
        """Why HalfCheetah stays out of the campaigns here: its wall time at ``frames`` per run, from the time table."""
        path = self.results / "time-table.csv"
        row = next((row for row in read_csv(path) if row["env"] == "halfcheetah_6x1"), None) if path.exists() else None
        if row is None:
            return []
        hours = {key: float(row[key]) * frames / 1000 / 3600 for key in ("maddpg_s_per_1000", "pmic_maddpg_s_per_1000")}
        total = runs_per_method * sum(hours.values())
        return [
            f"HalfCheetah stays out of the campaigns on this machine: the time table "
            f"(`benchmarks/results/time-table.csv`) gives {hours['maddpg_s_per_1000']:.1f} h (MADDPG) and "
            f"{hours['pmic_maddpg_s_per_1000']:.1f} h (PMIC-MADDPG) per {frames / 1e6:g}M frames for one run alone, "
            f"so {2 * runs_per_method} runs would take about {total:.0f} h.",
            "",
        ]

    def experiment_section(self, name: str, heading: str, notes: str, shaping=()) -> list[str]:
        folder = self.results / name
        lines = [f"## {heading}", ""]
        if not (folder / "final.csv").exists():
            progress = campaign_line(folder)
            if progress is not None:  # under way, nothing finished yet
                return lines + [progress, ""]
            return lines + [f"Not yet run: `python benchmarks/reproduce.py {name}`.", ""]
        meta = json.loads((folder / "experiment.json").read_text())
        table = read_csv(folder / "final.csv")
        rows = {row["configuration"]: row for row in table}
        lines += [
            commands_line(name, meta),
            f"- Budget: {meta['frames_per_run']} frames per run, seeds {seeds_of(meta)} "
            f"({meta['runs']} runs), launcher `{meta['launcher']}`; wall time {meta['wall_seconds'] / 60:.1f} min on "
            f"{meta.get('machine', 'this machine')}.",
            f"- Data: `benchmarks/results/{name}/runs/` (each run's config, overrides, summary, evaluation CSVs "
            f"and training return and bonus CSVs); aggregate: `final.csv`, `curves.csv`.",
            *filter(None, [defaults_line(folder, meta), campaign_line(folder), self.reused_line(name, meta)]),
            "",
        ]
        extra = [
            key
            for key in table[0]
            if key not in ("configuration", "seeds")
            and not key.startswith("final_")
            and not key.endswith(("_ci_low", "_ci_high"))
        ]
        header = [
            "configuration",
            "seeds",
            "final eval return, mean [95% CI]",
            "IQM [95% CI]",
            *[f"{key} [95% CI]" for key in extra],
        ]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in table:
            cells = [
                label(row["configuration"], name),
                row["seeds"],
                interval(row, "final_mean"),
                interval(row, "final_iqm"),
                *[interval(row, key) for key in extra],
            ]
            lines.append("| " + " | ".join(cells) + " |")
        base = random_mean(folder)
        if base is not None:
            above = [label(row["configuration"], name) for row in table if float(row["final_mean_ci_low"]) > base]
            lines += [
                "",
                f"A random policy, on each run's evaluation envs: mean return {base:.2f} over the "
                f"{len(list(folder.glob('runs/*/summary.json')))} runs{random_by_configuration(folder)}. "
                f"Final return clearly above it (95% "
                f"interval entirely above): {', '.join(above) if above else 'none of the configurations'}.",
            ]
        lines += ["", f"![learning curves]({os.path.relpath(folder / 'curves.png', self.out.parent)})", ""]
        of = EARLIER.get(name, name)
        if of in PAPER:
            paper = ", ".join(f"{key} {value}" for key, value in PAPER[of].items())
            lines += [f"The paper (final training return read off its plot): {paper}."]
            if of in SCALE_NOTES:
                lines += ["", SCALE_NOTES[of]]
            lines += [""]
        comparisons = [verdict(rows, "pmic.enabled=True", "pmic.enabled=False", name)]
        if of == "ablations":
            comparisons = [
                verdict(rows, "pmic.enabled=True", other)
                for other in ("pmic.dual_buffer=False", "pmic.alpha=0", "pmic.beta=0", "pmic.enabled=False")
            ]
        if of == "wildlife_rescue":
            comparisons.append(verdict(rows, "pmic.enabled=True", "pmic.beta=0"))
        if name == "exploration":
            gaussian = next((key for key in rows if "exploration.noise=gaussian" in key), None)
            comparisons = [verdict(rows, "pmic.enabled=False", gaussian)] if gaussian else []
        lines += [f"Ours: {text}" for text in comparisons if text] + [""]
        tested = preregistered_keys(folder.name)
        if tested and any(comparisons):
            lines += [
                "The table's intervals are percentile-bootstrap intervals, a description: at a few seeds they run "
                "narrower than t-intervals. The verdict on this comparison is the pre-registered test's "
                f"({', '.join(tested)}, above).",
                "",
            ]
        lines += late_evaluation_lines(folder, meta)
        lines += shaping_table(list(shaping), name)
        if of in AUTHORS_CLUB:
            lines += authors_scale_table(folder, of)
        if notes:
            lines += [notes, ""]
        return lines

    def reused_line(self, name: str, meta: dict) -> str | None:
        """Names the experiments whose runs this aggregate reused (:data:`REUSE`) when their folder now
        holds runs of another budget (a campaign replaced them): the table's reused rows then come from
        runs that only git history keeps."""
        stale = []
        for other in REUSE.get(name, []):
            other_meta = self.results / other / "experiment.json"
            if other_meta.exists():
                frames = json.loads(other_meta.read_text()).get("frames_per_run")
                if frames != meta["frames_per_run"]:
                    stale.append(f"`{other}` (now a campaign of {frames} frames per run)")
        if not stale:
            return None
        return f"- The rows reused from {', '.join(stale)} are its earlier {meta['frames_per_run']}-frame runs" + next(
            (
                f", kept in `benchmarks/results/{kept}/`."
                for kept, of in EARLIER.items()
                if of in REUSE[name] and (self.results / kept / "runs").is_dir()
            ),
            f", no longer in `benchmarks/results/`: git history keeps them "
            f"(`git log -- benchmarks/results/{REUSE[name][0]}/runs`).",
        )

    def log_var_section(self, names: list[str]) -> list[str]:
        """CLUB's mean log-variance (on D- batches) at fifths of training, mean over each experiment's PMIC runs."""
        fractions = (0.2, 0.4, 0.6, 0.8, 1.0)
        table = []
        for name in names:
            runs = [
                run
                for run in sorted((self.results / name / "runs").glob("*"))
                if (run / "logs/maddpg_pmic/scalars/train/club_log_var.csv").exists()
            ]
            if not runs:
                continue
            meta = json.loads((self.results / name / "experiment.json").read_text())
            frames, batch = meta["frames_per_run"], run_config(runs[0]).collector.frames_per_batch
            cells = []
            for fraction in fractions:
                values = [
                    v
                    for v in (
                        nearest(run / "logs/maddpg_pmic/scalars/train/club_log_var.csv", int(fraction * frames), batch)
                        for run in runs
                    )
                    if v is not None
                ]
                cells.append(f"{sum(values) / len(values):.3f}" if values else "n/a")
            table.append(f"| {name} | {len(runs)} | " + " | ".join(cells) + " |")
        if not table:
            return []
        return [
            "## CLUB's log-variance over training",
            "",
            "The mean log-variance of CLUB's q(u|s) on its D- batches (`train/club_log_var`), mean over the PMIC "
            "runs, at fifths of each run. The authors' range is (-1, 1): at -1 the variance has reached its "
            "floor e^-1, and CLUB's per-sample value can no longer grow as the exploration noise anneals.",
            "",
            "| experiment | runs | " + " | ".join(f"{int(100 * f)} %" for f in fractions) + " |",
            "|---|---|" + "---|" * len(fractions),
            *table,
            "",
        ]

    def notes_of(self, name: str) -> str:
        """What the page says under an experiment beyond its tables: here, where a diagnostic of its bonus is kept."""
        if name == "predator_prey_12" and (self.results / "pp12-club-growth.txt").exists():
            return (
                "Why the bonus outgrows the return here is not settled. CLUB's log-variance sits at its floor, so "
                "its term measures how far CLUB's predicted action co-varies with the batch's actions. A post hoc "
                "diagnostic (`benchmarks/results/pp12-club-growth.txt`, two seeds per variant to 204,800 frames) "
                "finds neither of two differences from the authors' code stopping that growth: 8 vectorised envs "
                "instead of 128, and tau 0.01 instead of 0.001; the spread between seeds exceeds the differences. "
                "The authors' figures above come from one run of theirs, which stopped before 150,000 steps."
            )
        return ""

    def shaping_summary(self, shaping: dict[str, list[tuple]]) -> str:
        """The "Shaping scale" bullet (from :func:`shaping_rows` per experiment): where PMIC's bonus
        outweighs the task's return, told apart by the defaults the runs had."""
        rows = [(name, row[0], row[2], row[3]) for name, experiment in shaping.items() for row in experiment]
        if not rows:
            return ""
        heavy = [row for row in rows if abs(row[2]) > abs(row[3])]
        if not heavy:
            return (
                "- **Shaping scale.** In every PMIC configuration the task's return outweighs PMIC's bonus over "
                "the last fifth of training (tables above)."
            )

        def listed(group):
            return ", ".join(f"{label(c)} on {name} ({bonus:.1f} against {ret:.1f})" for name, c, bonus, ret in group)

        old = [row for row in heavy if not current_defaults(self.results, row[0])]
        new = [row for row in heavy if current_defaults(self.results, row[0])]
        text = (
            "- **Shaping scale.** Where PMIC's bonus per episode outweighs the training return over the last "
            "fifth of training:"
        )
        if old:
            text += (
                f" with the old defaults, {listed(old)}: there CLUB's log-variance range of (-5, 5) let its "
                "variance follow the annealed exploration noise down and its per-sample value grow with "
                "1/variance, far past the authors' bonus (the Predator-Prey 3 table sets the current defaults "
                "beside theirs); these runs wait for a rerun on the current defaults."
            )
        if new:
            text += (
                f"{' With' if old else ' with'} the current defaults, {listed(new)}: at these budgets the task's "
                "return is still small, and the authors' own bonus per episode exceeds their training return at "
                "the same frames (their code on Predator-Prey 3); `pmic.alpha` and `pmic.beta` weigh the two "
                "terms."
            )
            if any(row[0] == "predator_prey_12" for row in new):
                text += (
                    " On 12 predators their bonus stayed below their return as far as their one run went, and ours "
                    "kept growing: its section says what is known of why."
                )
        return text

    def idle_lines(self, name: str) -> list[str]:
        """A note on the configurations whose every final evaluation episode ended in none of the joint
        behaviours (``other`` = 1 in every run) with a return of exactly 0: they learned to do nothing."""
        path = self.results / name / "final.csv"
        rows = read_csv(path) if path.exists() else []
        idle = [
            row["configuration"]
            for row in rows
            if "other" in row
            and float(row["other_ci_low"]) == 1.0
            and float(row["final_mean_ci_low"]) == float(row["final_mean_ci_high"]) == 0.0
        ]
        if not idle:
            return []
        return [
            f"- **Nothing rescued**: every final evaluation episode of every {', '.join(map(label, idle))} run ended "
            "in none of the joint behaviours (`other` = 1.00) with a return of exactly 0: the policy learned to "
            "stay out of trouble. Where that lies above the random policy's mean, it is because random play is "
            "sometimes penalised, not because a rescue was learned.",
            "",
        ]

    def gate_lines(self, name: str, failed_then: str | None = None) -> list[str]:
        """Wildlife Rescue's gate: where MADDPG has run alone (``--groups maddpg``), whether its final
        return lies above the random policy's mean, and what comes next either way (``failed_then``:
        what came of a failed gate, for an earlier one)."""
        path = self.results / name / "final.csv"
        rows = {row["configuration"]: row for row in read_csv(path)} if path.exists() else {}
        base = random_mean(self.results / name)
        if set(rows) != {"pmic.enabled=False"} or base is None:
            return []
        passed = float(rows["pmic.enabled=False"]["final_mean_ci_low"]) > base
        if passed:
            then = (
                "so PMIC-MADDPG and maximise-only run next at the same budget (`--groups pmic_maddpg,maximise_only`)."
            )
        else:
            then = failed_then or (
                "so the scenario is harder for MADDPG than the paper's: its documented free parameters are "
                "calibrated (by measurement, each change recorded in docs/wildlife-rescue.md) until MADDPG learns the "
                "safe behaviours, before PMIC-MADDPG and maximise-only run."
            )
        return [
            f"- **The gate** (MADDPG alone first): its final return {'lies' if passed else 'does not lie'} "
            f"entirely above the random policy's mean ({base:.2f}), {then}",
            "",
        ]

    def warmup_lines(self, name: str) -> list[str]:
        """A note on the PMIC runs whose bonus never switched on (D+ stayed below the warm-up),
        from their logged bonus and routing CSVs; nothing when every run's bonus switched on."""
        silent, total = [], 0
        for run in sorted((self.results / name / "runs").glob("*")):
            config = run_config(run)
            bonus = next(run.glob("logs/*/scalars/train/pmic_bonus.csv"), None)
            if config is None or not config.pmic.enabled or bonus is None:
                continue
            total += 1
            values = [float(v) for _, v in csv.reader(bonus.open())]
            if any(values):
                continue
            scalars = bonus.parent.parent / "pmic"
            silent.append(
                (
                    last_value(scalars / "positive_size.csv"),
                    last_value(scalars / "positive_min_return.csv"),
                    warmup_of(config),
                )
            )
        if not silent:
            return []
        warmup = " or ".join(sorted({f"{row[2]}" for row in silent}))
        sizes = ", ".join(f"{size:.0f}" if size is not None else "not logged" for size, _, _ in silent)
        lows = ", ".join(f"{low:g}" if low is not None else "not logged" for _, low, _ in silent)
        return [
            f"- **The bonus never switched on in {len(silent)} of the {total} PMIC runs**: their logged bonus is 0 "
            f"throughout. D+ ended with {sizes} transitions, below the warm-up of {warmup} transitions "
            f"(`pmic.warmup_transitions`), its lowest return being {lows}. D+ admits only episodes whose return "
            "strictly beats its lowest one (and the moving mean), as in the paper and the authors' code: with an "
            "end-of-episode reward that is 0 in most episodes, D+ stops growing once its lowest return is 0 or "
            "above, a few episodes into the run, and PMIC-MADDPG then trains as plain MADDPG.",
            "",
        ]

    def budget_summary(self, names: list[str]) -> str:
        """The "Budgets" bullet, from the committed results: frames, wall time, and what separated."""
        done = [name for name in names if (self.results / name / "final.csv").exists()]
        if not done:
            return "- **Budgets.** No experiment has been run yet."
        metas = {name: json.loads((self.results / name / "experiment.json").read_text()) for name in done}
        frames = sorted({meta["frames_per_run"] for meta in metas.values()})
        wall = sum(meta["wall_seconds"] for meta in metas.values()) / 60
        above, separated = [], []
        for name in done:
            table = read_csv(self.results / name / "final.csv")
            base = random_mean(self.results / name)
            if base is not None:
                above += [
                    f"{label(row['configuration'])} on {name}"
                    for row in table
                    if float(row["final_mean_ci_low"]) > base
                ]
            separated += [
                f"{label(a['configuration'])} vs {label(b['configuration'])} on {name}"
                for i, a in enumerate(table)
                for b in table[i + 1 :]
                if not overlap(a, b)
            ]
        text = (
            f"- **Budgets.** The paper trains for millions of steps with 10 seeds; these sweeps give each run "
            f"{' or '.join(str(f) for f in frames)} frames (the tables above), {wall:.0f} min of wall time for "
            f"{len(done)} experiment{'s' if len(done) != 1 else ''} together on 2 CPU cores. Final returns whose "
            f"95% interval lies entirely above the random policy's mean: {', '.join(above) if above else 'none'}. "
            f"Pairs of configurations whose 95% bootstrap intervals do not overlap (a description; the "
            f"pre-registered comparisons above give the verdicts): "
            f"{', '.join(separated) if separated else 'none'}."
        )
        if not separated:
            text += (
                " No comparison is separated at these budgets: a statement about the budget, not a refutation "
                "of the paper; rerun with `--frames` raised (the commands above) to test the claims."
            )
        return text

    def mi_section(self) -> list[str]:
        """The estimators' table on scripted joint behaviours, from the Wildlife Rescue campaign's PMIC
        runs, else from the earlier sweep's (:data:`EARLIER`), saying so."""
        earlier = [kept for kept, of in EARLIER.items() if of == "wildlife_rescue"]
        name = next(
            (n for n in ("wildlife_rescue", *earlier) if (self.results / n / "mi_by_behaviour.csv").exists()),
            "wildlife_rescue",
        )
        path = self.results / name / "mi_by_behaviour.csv"
        lines = ["## What the trained estimators say about each joint behaviour (Fig. 1d in miniature)", ""]
        if not path.exists():
            return lines + [
                "Not yet run: `python benchmarks/wildlife_mi.py outputs/reproduce/wildlife_rescue/"
                "pmic_maddpg --out benchmarks/results/wildlife_rescue`.",
                "",
            ]
        rows = read_csv(path)
        behaviours = list(dict.fromkeys(row["behaviour"] for row in rows))
        lines += [
            "Each PMIC-MADDPG run's final MINE (trained on D+) and CLUB (trained on D-), on transitions of "
            "scripted joint behaviours (`benchmarks/wildlife_mi.py`); mean over the runs [95% bootstrap CI], nats."
            + (
                ""
                if name == "wildlife_rescue"
                else f" These are the runs of `benchmarks/results/{name}/` (the earlier sweep), until the campaign's "
                "PMIC-MADDPG runs have finished."
            ),
            "",
            "| behaviour | MINE | CLUB |",
            "|---|---|---|",
        ]
        for behaviour in behaviours:
            cells = {row["estimator"]: row for row in rows if row["behaviour"] == behaviour}
            lines.append(
                f"| {behaviour} | "
                + " | ".join(
                    f"{float(cells[e]['mean']):.3f} [{float(cells[e]['ci_low']):.3f}, {float(cells[e]['ci_high']):.3f}]"
                    for e in ("MINE", "CLUB")
                )
                + " |"
            )
        picture = os.path.relpath(self.results / name / "mi_by_behaviour.png", self.out.parent)
        lines += [
            "",
            f"![MI by behaviour]({picture})",
            "",
            "The paper's Fig. 1d shows MINE's estimate highest on the optimal behaviour. Here MINE is "
            "trained on whatever D+ held at the end of its run (the table above says which joint "
            "behaviours the PMIC policies reached); the scripted full-force trajectories lie outside the "
            "state-action region it was trained on, where its critic extrapolates (hence large negative "
            "lower bounds). Read this table as a check of the pipeline, not as a reproduction of Fig. 1d.",
            "",
        ]
        if not current_defaults(self.results, name):
            lines[-1:-1] = [
                "These runs' MINE had linear-output encoders (the old default). The default now ends each "
                "encoder in the Leaky ReLU, as the authors' code does, which keeps the critic from going far "
                "negative off its training data (`tests/test_estimators.py` measures it on inputs scaled "
                "x5); a rerun of this table waits for the Wildlife Rescue rerun.",
                "",
            ]
        return lines

    def time_section(self) -> list[str]:
        path = self.results / "time-table.csv"
        lines = ["## Time per 1000 frames (the paper's time table)", ""]
        if not path.exists():
            return lines + ["Not yet run: `python benchmarks/time_table.py`.", ""]
        rows = read_csv(path)
        paper = PAPER["time_table"]
        lines += [
            "`python benchmarks/time_table.py` (runs alternate, median of the repeats, each run's own "
            "training clock; nothing else running):",
            "",
            "| env | MADDPG s/1000 | PMIC-MADDPG s/1000 | ratio | frames per run | repeats | torch threads |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in rows:
            lines.append(
                f"| {row['env']} | {row['maddpg_s_per_1000']} | {row['pmic_maddpg_s_per_1000']} | "
                f"{row['ratio']}x | {row['frames_per_run']} | {row['repeats']} | {row['torch_threads']} |"
            )
        ratio = paper["PMIC-MADDPG s/1000 steps"] / paper["MADDPG s/1000 steps"]
        lines += [
            "",
            f"The paper, HalfCheetah 6x1: MADDPG {paper['MADDPG s/1000 steps']} s, PMIC-MADDPG "
            f"{paper['PMIC-MADDPG s/1000 steps']} s per 1000 steps ({ratio:.2f}x), on its own hardware.",
            "",
        ]
        return lines

    def lines(self) -> list[str]:
        """The page, line by line."""
        lines = [
            "# Results",
            "",
            "Written by `python benchmarks/write_results.py` from the files under `benchmarks/results/`; "
            "no number below is typed by hand. Each experiment is one command (`benchmarks/reproduce.py`), "
            "a Hydra sweep over seeds on hydra-submitit-launcher, aggregated by `benchmarks/aggregate.py` "
            "(mean and IQM with 95% stratified-bootstrap intervals from `rliable`; curves with 95% "
            "percentile-bootstrap bands over seeds). Budgets are far below the paper's (millions of "
            "steps): these runs show what minutes per seed on a 2-core CPU give, not the paper's "
            "asymptotic numbers.",
            "",
        ]
        shaping = {name: shaping_rows(self.results, name) for name in EXPERIMENTS}
        lines += self.preregistered_section()
        lines += self.no_tuning_section()
        lines += self.experiment_section(
            "wildlife_rescue",
            "Wildlife Rescue (the paper's Fig. 1c and 1e)",
            "Joint-behaviour columns: the fraction of each run's final evaluation episodes (32 deterministic "
            "episodes) that ended tiger/tiger, deer/deer, cat/cat or otherwise, mean over seeds [95% CI]. The "
            "paper reports PMIC-MADDPG reaching tiger/tiger most often and MADDPG settling on safer behaviours.",
            shaping["wildlife_rescue"],
        )
        lines += (
            self.gate_lines("wildlife_rescue")
            + self.idle_lines("wildlife_rescue")
            + self.warmup_lines("wildlife_rescue")
        )
        lines += self.positive_buffer_lines("wildlife_rescue")
        lines += self.earlier_sweep_section(
            "wildlife_rescue_uncalibrated",
            "Wildlife Rescue",
            made="on the scenario's former defaults (catch radius 0.12)",
            before="the calibration",
            also=" (joint-behaviour columns as above)",
        )
        lines += self.gate_lines(
            "wildlife_rescue_uncalibrated",
            failed_then="so the scenario's free parameters were calibrated by short MADDPG sweeps, each change "
            "recorded with its measured effect in [wildlife-rescue.md](wildlife-rescue.md#calibration), and the "
            "gate reran on the calibrated scenario (above).",
        )
        lines += self.earlier_sweep_section(
            "wildlife_rescue_192k",
            "Wildlife Rescue",
            made="as one group of MADDPG and PMIC-MADDPG, at the scenario's defaults of its commit",
            also=" (joint-behaviour columns: the fraction of each run's final evaluation episodes that ended "
            "tiger/tiger, deer/deer, cat/cat or otherwise)",
        )
        lines += self.idle_lines("wildlife_rescue_192k") + self.warmup_lines("wildlife_rescue_192k")
        lines += self.mi_section()
        lines += self.experiment_section(
            "cooperative_navigation",
            "Cooperative Navigation",
            "Where the paper has PMIC-MADDPG ahead, here the two are level at 4M frames. The likely reason, read "
            "off the table above and not yet tested by a run: PMIC's bonus is a small part of the training return "
            "here (compare Predator-Prey 3 below, where it is a quarter of it and PMIC-MADDPG pulled ahead late), "
            "so the shaped reward differs little from MADDPG's. Raising `pmic.alpha` and `pmic.beta` would test it.",
            shaping["cooperative_navigation"],
        )
        lines += self.earlier_sweep_section("cooperative_navigation_480k", "Cooperative Navigation")
        lines += self.experiment_section("predator_prey", "Predator-Prey, 3 predators", "", shaping["predator_prey"])
        lines += self.earlier_sweep_section(
            "predator_prey_480k",
            "Predator-Prey, 3 predators",
            ", and the exploration table below reuses their MADDPG and PMIC-MADDPG rows",
        )
        for n in (6, 12, 24):
            name = f"predator_prey_{n}"
            lines += self.experiment_section(name, f"Predator-Prey, {n} predators", self.notes_of(name), shaping[name])
        lines += self.experiment_section(
            "qmix_predator_prey",
            "Predator-Prey, 3 predators, discrete moves: PMIC-QMIX against QMIX",
            "TorchRL's QMIX (`examples/qmix_pmic.py`) at the example's defaults for `env=predator_prey`, which the "
            "gate kept (P3, above); PMIC's weights alpha 0.1 and beta 1, fixed by P3's screens "
            "(`benchmarks/results/qmix_pmic_screen/`) before the comparison's runs.",
            shaping["qmix_predator_prey"],
        )
        for layout in ("6x1", "2x3"):
            name = f"halfcheetah_{layout}"
            lines += self.experiment_section(
                name,
                f"MA-MuJoCo HalfCheetah {layout}",
                "With the paper's 50-step segments for D+ and D-. REFERENCE-NOTES.md reads no final return off the "
                "paper's MA-MuJoCo plot, so no paper figure stands beside ours.",
                shaping[name],
            )
        lines += self.halfcheetah_budget_lines()
        lines += self.experiment_section(
            "exploration",
            "MADDPG's exploration noise on Predator-Prey, 3 predators",
            "The paper does not say how MADDPG explores; the authors' code uses one OU process scaled 0.3 -> 0 over "
            "25,000 episodes, which is our default (`exploration.noise=ou`). This table sets MADDPG with it (the "
            "predator_prey experiment's runs) beside MADDPG with the Gaussian schedule the project used before "
            "(`exploration.noise=gaussian exploration.annealing_frames=500000`, 3 seeds; the settings line above is "
            "theirs).",
            shaping["exploration"],
        )
        lines += self.experiment_section(
            "ablations",
            "Ablations on Predator-Prey, 3 predators",
            "On the task where PMIC separated most from MADDPG, at its campaign's budget; the full-method and "
            "MADDPG rows are the predator_prey campaign's runs.",
            shaping["ablations"],
        )
        lines += self.experiment_section(
            "ablations_cooperative_navigation_480k",
            "Ablations on Cooperative Navigation: the 480k-frame sweep before the campaigns",
            "These ablations ran before the estimator-scale fixes (settings line above) and are not rerun on "
            "Cooperative Navigation: the campaign's ablations are on Predator-Prey 3 (above). Their full-method "
            "and MADDPG rows are those of an older Cooperative Navigation sweep (its final table, kept in "
            "`final.csv`).",
            shaping_rows(self.results, "ablations_cooperative_navigation_480k"),
        )
        lines += self.log_var_section(
            ["wildlife_rescue", "wildlife_rescue_192k", "cooperative_navigation", "cooperative_navigation_480k"]
            + ["predator_prey", "predator_prey_480k"]
        )
        lines += self.time_section()
        lines += self.other_results_section()
        lines += [
            "## Where we differ from the paper, and why",
            "",
            self.budget_summary([*EXPERIMENTS, *EARLIER]),
            *filter(None, [self.shaping_summary(shaping)]),
            "- **Wildlife Rescue** is our own reading of a scenario the paper only sketches (rules in "
            "`torchrl_pmic/envs/wildlife_rescue.py`), with three measured departures from the paper's "
            "settings (`conf/tuned/wildlife_rescue.yaml`, `conf/tuned/maddpg/wildlife_rescue.yaml`).",
            "- **Reward scales** differ where noted under each experiment.",
            "- **The time table** is measured on this machine, the paper's on its own; compare the ratios.",
            "",
        ]
        return lines


def write_page(results: Path, out: Path) -> Path:
    """Writes the results page from ``results`` to ``out`` (its folder made where missing); returns ``out``.

    Args:
        results (Path): the results folder (``benchmarks/results/``).
        out (Path): the page (``docs/RESULTS.md``).
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(ResultsPage(results, out).lines()).rstrip() + "\n")
    return out
