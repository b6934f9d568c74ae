"""docs/RESULTS.md's pre-registered comparisons: a verdict by the fixed test only once every planned run finished."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("scipy")

from reproduction.statistics import compare, holm, mann_whitney_exact  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
PMIC = [10.0, 6.0, 12.5, 8.0]
MADDPG = [1.0, 4.0, 2.5, 5.0]


def _campaign(results: Path, finals: dict[str, list[float]], planned_seeds: int) -> None:
    experiment = results / "predator_prey"
    frames_done = {}
    index = 0
    for enabled, values in finals.items():
        for seed in range(planned_seeds):
            frames_done[f"maddpg_and_pmic/pmic.enabled={enabled},seed={seed}"] = 600 if seed < len(values) else 200
            if seed >= len(values):
                continue
            run = experiment / "runs" / f"{index:03d}"
            index += 1
            (run / ".hydra").mkdir(parents=True)
            (run / ".hydra" / "overrides.yaml").write_text(
                f"- seed={seed}\n- pmic.enabled={enabled}\n- env=predator_prey\n"
            )
            (run / "summary.json").write_text(json.dumps({"frames": 600, "final_eval_return": values[seed]}))
            curve = run / "logs" / "maddpg_pmic" / "scalars" / "eval" / "return.csv"
            curve.parent.mkdir(parents=True)
            # evaluations at 0, 300, 500 and 600 frames: the last fifth (after 480) holds 500 and 600
            curve.write_text(f"0,0.0\n300,1.0\n500,{values[seed] - 1}\n600,{values[seed]}\n")
    meta = {"frames_per_run": 600, "milestone_frames": 300, "seeds": "0", "frames_done": frames_done}
    experiment.mkdir(parents=True, exist_ok=True)
    (experiment / "experiment.json").write_text(json.dumps(meta))


def _page(tmp_path: Path) -> str:
    page = tmp_path / "RESULTS.md"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "write_results.py"), "--results", str(tmp_path / "results"),
         "--out", str(page)],
        check=True, capture_output=True,
    )  # fmt: skip
    text = page.read_text()
    return text[text.index("### P1.") : text.index("### P2.")]


def test_a_finished_primary_comparison_gets_its_verdict_from_holm_over_the_three_of_its_family(tmp_path):
    from reproduction.results_page import p_value

    _campaign(tmp_path / "results", {"True": PMIC, "False": MADDPG}, planned_seeds=4)
    section = _page(tmp_path)
    result = compare(PMIC, MADDPG)
    adjusted = holm([result.p_welch, 1.0, 1.0])[0]  # P2 and P3 have not run: they enter at p = 1
    assert adjusted == pytest.approx(3 * result.p_welch) and adjusted < 0.05
    assert (
        f"**Verdict: PMIC better** (Holm-adjusted Welch p {adjusted:.3f} in its family, the second campaign (P1, P2, "
        f"P3); difference {result.difference})."
    ) in section
    assert (
        f"| primary | PMIC-MADDPG 4 / MADDPG 4 | {result.mean_a} / {result.mean_b} | {result.bootstrap_a} / "
        f"{result.bootstrap_b} | {result.difference} | {result.difference_bootstrap} | {p_value(result.p_welch)} | "
        f"{p_value(result.p_permutation)} | {p_value(mann_whitney_exact(PMIC, MADDPG))} |"  # S4: not post hoc
    ) in section
    late = compare([v - 0.5 for v in PMIC], [v - 0.5 for v in MADDPG])  # the mean of the 500- and 600-frame ones
    assert (
        f"| secondary (S2): mean of the last fifth's evaluations | 4 / 4 | {late.mean_a} / {late.mean_b} |" in section
    )
    # the Mann-Whitney test of the S2 values is no entry's: post hoc
    assert f"| {p_value(late.p_mann_whitney)} (post hoc) |" in section.split("secondary (S2)")[1].splitlines()[0]


def test_an_unfinished_comparison_has_no_verdict_and_its_interim_figures_are_post_hoc(tmp_path):
    _campaign(tmp_path / "results", {"True": PMIC[:3], "False": MADDPG[:3]}, planned_seeds=4)
    section = _page(tmp_path)
    assert "Not finished: 3 of 4 PMIC-MADDPG runs and 3 of 4 MADDPG runs done. No verdict yet." in section
    assert "Verdict" not in section
    assert "| post hoc (interim: runs seen before or while the comparison runs) | PMIC-MADDPG 3 / MADDPG 3 |" in section


def test_the_experiments_post_hoc_late_measure_is_told_apart_from_the_preregistered_s2(tmp_path):
    from reproduction.results_page import late_evaluation_lines

    _campaign(tmp_path / "results", {"True": PMIC, "False": MADDPG}, planned_seeds=4)
    folder = tmp_path / "results" / "predator_prey"
    text = "\n".join(late_evaluation_lines(folder, json.loads((folder / "experiment.json").read_text())))
    assert text.startswith("A second measure, chosen after this campaign's final evaluations were seen")
    assert "This is not the pre-registered S2 (P1, above)" in text
    assert "S2 takes the evaluations after 480 frames, this measure those from 480 frames on" in text


def test_p3_says_whether_its_gate_passed_run_by_run(tmp_path):
    from reproduction.results_page import gate_lines

    folder = tmp_path / "qmix_gate"
    assert gate_lines(folder) == []  # no runs yet: nothing said
    for index, (final, random) in enumerate([(70.3125, 0.3125), (0.25, 0.3125)]):
        (folder / "runs" / f"{index:03d}").mkdir(parents=True)
        summary = {"final_eval_return": final, "random_return": random}
        (folder / "runs" / f"{index:03d}" / "summary.json").write_text(json.dumps(summary))
    (line, _) = gate_lines(folder)
    assert "per run: 70.31 against 0.31, 0.25 against 0.31. Not every run beat it: the gate failed." in line
    (folder / "runs" / "001" / "summary.json").write_text(json.dumps({"final_eval_return": 5, "random_return": 0}))
    assert gate_lines(folder)[0].endswith("5.00 against 0.00. Every run beat it: the gate passed.")


def _folder(results: Path, name: str, arms: dict[str, list[float]], seeds=None) -> None:
    """An experiment of finished 600-frame runs: ``{"key=value,key=value": per-seed finals}`` (of ``seeds``,
    0, 1, ... unless given)."""
    experiment, frames_done = results / name, {}
    for index, (overrides, values) in enumerate(arms.items()):
        for seed, final in zip(seeds or range(len(values)), values):
            frames_done[f"group/{overrides},seed={seed}"] = 600
            run = experiment / "runs" / f"{index:02d}{seed}"
            (run / ".hydra").mkdir(parents=True)
            items = [*overrides.split(","), f"seed={seed}"]
            (run / ".hydra" / "overrides.yaml").write_text("".join(f"- {item}\n" for item in items))
            (run / "summary.json").write_text(json.dumps({"frames": 600, "final_eval_return": final}))
            curve = run / "logs" / "maddpg_pmic" / "scalars" / "eval" / "return.csv"
            curve.parent.mkdir(parents=True)
            curve.write_text(f"0,0.0\n300,1.0\n600,{final}\n")
    meta = {"frames_per_run": 600, "milestone_frames": 300, "seeds": "0", "frames_done": frames_done}
    (experiment / "experiment.json").write_text(json.dumps(meta))


def test_n1_gets_its_verdict_from_holm_over_its_six_tests_and_the_decision_rule(tmp_path):
    from reproduction.results_page import p_value
    from reproduction.statistics import noninferiority_test

    results = tmp_path / "results"
    reproduction, maddpg = [5.0, 6.0, 7.0, 6.5, 5.5], [1.0, 2.0, 2.5, 1.5, 3.0]
    no_tuning = {  # level with the reproduction's weights on two tasks, far below it on Wildlife Rescue
        "cooperative_navigation": [5.2, 6.1, 6.8, 6.4, 5.9],
        "predator_prey": [5.4, 6.3, 7.2, 6.0, 5.6],
        "wildlife_rescue": [1.0, 1.5, 2.0, 0.5, 1.2],
    }
    for task, values in no_tuning.items():
        _folder(results, task, {"pmic.enabled=True": reproduction, "pmic.enabled=False": maddpg})
        no_tuning_arm = {"pmic.enabled=True,pmic.weights=reward_scale,pmic.positive_ties=replace_oldest": values}
        ties = {"pmic.enabled=True,pmic.positive_ties=replace_oldest": [4.0, 5.0, 6.0, 5.5, 4.5]}
        _folder(results, f"no_tuning_{task}", {**no_tuning_arm, **(ties if task == "wildlife_rescue" else {})})
    for run in sorted((results / "no_tuning_wildlife_rescue" / "runs").glob("00*")):  # no tuning's: a new machine
        summary = json.loads((run / "summary.json").read_text())
        summary["compact_resumes"] = [{"frames": 300, "refilled_transitions": 300, "seconds": 1.0}]
        (run / "summary.json").write_text(json.dumps(summary))
    page = tmp_path / "RESULTS.md"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "write_results.py"), "--results", str(results), "--out", str(page)],
        check=True, capture_output=True,
    )  # fmt: skip
    text = page.read_text()
    section = text[text.index("## N1.") : text.index("## ", text.index("## N1.") + 1)]
    margins = {"cooperative_navigation": 3.68, "predator_prey": 5.48, "wildlife_rescue": 1.02}
    p = []
    for task, values in no_tuning.items():
        p += [noninferiority_test(values, reproduction, margins[task])[2], compare(values, maddpg).p_welch]
    adjusted = holm(p)
    assert adjusted[4] > 0.05 and all(value < 0.05 for value in adjusted[:4])  # NI fails on Wildlife Rescue only
    for value in adjusted:
        assert f"| {p_value(value)} | " in section
    assert "| NI (margin 1.02) against the reproduction's weights | Wildlife Rescue | 5 / 5 |" in section
    assert '**Verdict: "PMIC, no tuning" stays an option** (NI is not shown on all three tasks;' in section
    assert "SUP holds on Cooperative Navigation, Predator-Prey 3)." in section
    ties = compare([4.0, 5.0, 6.0, 5.5, 4.5], reproduction)
    assert f"| secondary | PMIC-MADDPG, ties enter D+ 5 / PMIC-MADDPG 5 | {ties.mean_a} / {ties.mean_b} |" in section
    assert f"| {p_value(ties.p_mann_whitney)} (post hoc) |" in section  # no entry names a Mann-Whitney test there
    assert "Entry: commit 89edbc5; amendments: none." in section
    assert (
        "Runs resumed from compact state (main replay refilled, see docs/reproducing.md; the shared rule counts them "
        "per arm): Cooperative Navigation: PMIC, no tuning 0 of 5, PMIC-MADDPG (the reproduction's weights) 0 of 5, "
        "MADDPG 0 of 5; Predator-Prey 3:" in section
    )
    assert (
        "Wildlife Rescue: PMIC, no tuning 5 of 5 (at 300 frames), PMIC-MADDPG (the reproduction's weights) 0 of 5"
        in (section)
    )


def test_n1_tables_the_bonus_against_the_return_per_arm_of_the_entry_seeds_only(tmp_path):
    from reproduction.results_page import ResultsPage

    results = tmp_path / "results"
    # the reproduction's campaign has a sixth seed (seed 5): N1's arm is seeds 0-4
    _folder(results, "predator_prey", {"pmic.enabled=True": [5.0] * 6, "pmic.enabled=False": [1.0] * 5})
    _folder(results, "no_tuning_predator_prey", {"pmic.enabled=True,pmic.weights=reward_scale": [4.0] * 5})

    def train_logs(run: Path, bonus_per_step: float, mine_term: float | None, ret: float) -> None:
        (run / ".hydra" / "config.yaml").write_text("pmic:\n  enabled: true\nenv:\n  max_steps: 25\n")
        train = run / "logs" / "maddpg_pmic" / "scalars" / "train"
        train.mkdir(parents=True)
        (train / "pmic_bonus.csv").write_text(f"0,0.0\n500,{bonus_per_step}\n")  # the last fifth: frames >= 400
        (train / "return.csv").write_text(f"0,0.0\n500,{ret}\n")
        if mine_term is not None:
            (train / "pmic_bonus_mine_per_episode.csv").write_text(f"0,0.0\n500,{mine_term}\n")
            club_term = 25 * bonus_per_step - mine_term
            (train / "pmic_bonus_club_per_episode.csv").write_text(f"0,0.0\n500,{club_term}\n")

    for seed in range(5):
        train_logs(results / "no_tuning_predator_prey" / "runs" / f"00{seed}", -0.1 * (seed + 1), -1.0, 20.0)
        train_logs(results / "predator_prey" / "runs" / f"00{seed}", -0.4, None, 40.0)
    train_logs(results / "predator_prey" / "runs" / "005", -40.0, None, 40.0)  # not N1's: must not count
    lines = ResultsPage(results, tmp_path / "RESULTS.md").no_tuning_shaping_lines()
    # no tuning: bonus per episode 25 x mean(-0.1 .. -0.5) = -7.5, MINE -1, CLUB -6.5, against a return of 20
    assert "| Predator-Prey 3 | PMIC, no tuning | 5 | -7.50 | -1.00 | -6.50 | 20.00 | 38 % |" in lines
    # the reproduction's weights, seeds 0-4: 25 x -0.4 = -10 against 40; its runs logged no terms
    assert (
        "| Predator-Prey 3 | PMIC-MADDPG (the reproduction's weights) | 5 | -10.00 | n/a | n/a | 40.00 | 25 % |"
        in lines
    )
    assert not any(line.startswith("| Cooperative Navigation") for line in lines)  # no runs there
    assert not any(line.startswith("| Wildlife Rescue") for line in lines)


def test_n1_tables_the_tie_rule_alones_bonus_beside_the_no_tuning_arms_on_wildlife_rescue(tmp_path):
    from reproduction.results_page import ResultsPage

    results = tmp_path / "results"
    no_tuning = "pmic.enabled=True,pmic.weights=reward_scale,pmic.positive_ties=replace_oldest"
    ties = "pmic.enabled=True,pmic.positive_ties=replace_oldest"
    _folder(results, "no_tuning_wildlife_rescue", {no_tuning: [1.0] * 5, ties: [2.0] * 5})
    for index, bonus in ((0, -0.01), (1, -0.1)):
        for seed in range(5):
            run = results / "no_tuning_wildlife_rescue" / "runs" / f"{index:02d}{seed}"
            (run / ".hydra" / "config.yaml").write_text("pmic:\n  enabled: true\nenv:\n  max_steps: 100\n")
            train = run / "logs" / "maddpg_pmic" / "scalars" / "train"
            train.mkdir(parents=True)
            (train / "pmic_bonus.csv").write_text(f"0,0.0\n500,{bonus}\n")
            (train / "return.csv").write_text("0,0.0\n500,-2.0\n")
    lines = ResultsPage(results, tmp_path / "RESULTS.md").no_tuning_shaping_lines()
    assert "| Wildlife Rescue | PMIC, no tuning | 5 | -1.00 | n/a | n/a | -2.00 | 50 % |" in lines
    assert "| Wildlife Rescue | PMIC-MADDPG, ties enter D+ | 5 | -10.00 | n/a | n/a | -2.00 | 500 % |" in lines


def test_n1_on_wildlife_rescue_tables_each_arms_joint_behaviours_and_what_d_plus_held(tmp_path):
    from reproduction.results_page import ResultsPage

    results = tmp_path / "results"
    page = ResultsPage(results, tmp_path / "RESULTS.md")
    _folder(results, "wildlife_rescue", {"pmic.enabled=True": [3.0] * 5, "pmic.enabled=False": [2.0] * 5})
    no_tuning = (
        "pmic.enabled=True,pmic.weights=reward_scale,pmic.alpha=0.1,pmic.beta=0.1,pmic.positive_ties=replace_oldest"
    )
    _folder(results, "no_tuning_wildlife_rescue", {no_tuning: [4.0] * 5})
    assert page.no_tuning_wildlife_lines() == []  # no routing logs of N1's own runs: nothing to set beside the others

    def summary(run: Path, tiger: float, other: float) -> None:
        info = json.loads((run / "summary.json").read_text())
        info |= {"final_eval_tiger_tiger": tiger, "final_eval_deer_deer": 0.0, "final_eval_cat_cat": 0.0}
        (run / "summary.json").write_text(json.dumps(info | {"final_eval_other": other}))

    for seed in range(5):
        summary(results / "wildlife_rescue" / "runs" / f"00{seed}", 0.0, 1.0)  # the reproduction's weights
        summary(results / "wildlife_rescue" / "runs" / f"01{seed}", 0.0, 1.0)  # MADDPG
        run = results / "no_tuning_wildlife_rescue" / "runs" / f"00{seed}"
        summary(run, 0.25 * (seed % 2), 1 - 0.25 * (seed % 2))  # tiger/tiger in a quarter of seeds 1 and 3's
        routing = run / "logs" / "maddpg_pmic" / "scalars" / "pmic"
        routing.mkdir(parents=True)
        # D+ by fifths of the 600 frames: its lowest return 1 until 360, then 7 (and its highest 7) to the end
        (routing / "positive_min_return.csv").write_text("120,1.0\n240,1.0\n360,7.0\n480,7.0\n600,7.0\n")
        (routing / "positive_mean_return.csv").write_text("120,3.0\n240,4.0\n360,7.0\n480,7.0\n600,7.0\n")
        (routing / "positive_max_return.csv").write_text("120,6.0\n240,7.0\n360,7.0\n480,7.0\n600,7.0\n")
    lines = page.no_tuning_wildlife_lines()
    assert (
        "| PMIC, no tuning | 5 | 0.10 [0.00, 0.25] | 0.00 [0.00, 0.00] | 0.00 [0.00, 0.00] | 0.90 [0.75, 1.00] |"
        in lines
    )
    assert "| PMIC-MADDPG (the reproduction's weights) | 5 | 0.00 [0.00, 0.00] |" in "\n".join(lines)
    assert any(line.startswith("| MADDPG | 5 | ") for line in lines)
    assert not any(line.startswith("| PMIC-MADDPG, ties enter D+") for line in lines)  # none of its runs yet
    assert "| PMIC, no tuning | 0 | 1 / 3.0 / 6 | 1 / 4.0 / 7 | 7 / 7.0 / 7 | 7 / 7.0 / 7 | 7 / 7.0 / 7 |" in lines
    assert any(line.startswith("In 5 of the 5 PMIC, no tuning runs, D+'s lowest and highest return") for line in lines)


def _full_page(tmp_path: Path) -> str:
    page = tmp_path / "RESULTS.md"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "write_results.py"), "--results", str(tmp_path / "results"),
         "--out", str(page)],
        check=True, capture_output=True,
    )  # fmt: skip
    return page.read_text()


def _section(text: str, key: str) -> str:
    """The page's section of one pre-registered comparison, to the next heading."""
    start = text.index(f"### {key}.")
    ends = [i for i in (text.find("\n### ", start + 4), text.find("\n## ", start + 4)) if i >= 0]
    return text[start : min(ends)]


def test_holm_runs_within_each_family_and_an_unfinished_comparison_enters_its_own_at_one():
    from reproduction.results_statistics import families, holm_adjusted_welch

    assert families() == {"second campaign": ["P1", "P2", "P3"], "third campaign": ["P4", "P5", "P6"]}

    def runs(values):
        return {seed: {"final": value} for seed, value in enumerate(values)}

    p1, p4 = compare(PMIC, MADDPG).p_welch, compare(MADDPG, [0.5, 3.0, 1.5, 2.0]).p_welch
    alone = holm_adjusted_welch({"P1": (runs(PMIC), runs(MADDPG))})
    both = holm_adjusted_welch({"P1": (runs(PMIC), runs(MADDPG)), "P4": (runs(MADDPG), runs([0.5, 3.0, 1.5, 2.0]))})
    assert alone["P1"] == both["P1"] == pytest.approx(holm([p1, 1.0, 1.0])[0])  # P4 leaves P1's family alone
    assert both["P4"] == pytest.approx(holm([p4, 1.0, 1.0])[0])  # P5 and P6 unfinished: p = 1 in their family
    assert alone["P4"] == alone["P5"] == alone["P6"] == 1.0


def test_the_committed_p1_p3_keep_their_holm_adjusted_p_whatever_the_third_campaign_holds():
    from reproduction.results_data import arm_runs
    from reproduction.results_statistics import PREREGISTERED, finished_comparisons, holm_adjusted_welch

    results = ROOT / "benchmarks" / "results"
    read = {entry.key: (arm_runs(results, entry.a), arm_runs(results, entry.b)) for entry in PREREGISTERED}
    finished = finished_comparisons(read)
    assert {"P1", "P2", "P3"} <= set(finished)
    welch = [
        compare(*([v["final"] for v in side.values()] for side in finished[key])).p_welch for key in ("P1", "P2", "P3")
    ]
    adjusted = holm_adjusted_welch(finished)
    assert [adjusted[key] for key in ("P1", "P2", "P3")] == pytest.approx(holm(welch))
    assert [round(adjusted[key], 3) for key in ("P1", "P2", "P3")] == [0.032, 0.154, 0.154]  # as committed


def test_p2_stays_pinned_to_seeds_0_4_when_its_folder_holds_more(tmp_path):
    from reproduction.results_data import arm_runs
    from reproduction.results_statistics import PREREGISTERED

    results = tmp_path / "results"
    _folder(results, "predator_prey_12", {"pmic.enabled=True": [9.0, 8.0, 7.0, 6.0, 5.0, 40.0],
                                          "pmic.enabled=False": [1.0, 2.0, 3.0, 4.0, 5.0, 0.0]})  # fmt: skip
    p2 = next(entry for entry in PREREGISTERED if entry.key == "P2")
    for arm in (p2.a, p2.b):
        runs, planned = arm_runs(results, arm)
        assert (sorted(runs), planned) == ([0, 1, 2, 3, 4], 5)


def _p5_folders(results: Path, seeds: list[int]) -> None:
    """P5's two folders as reproduce.py and Hydra write them: the planned runs' keys from paper.py's groups, and
    each run's overrides.yaml as Hydra writes a multirun job's (swept values parsed, the others as given)."""
    from reproduction.campaign import plan_runs
    from reproduction.paper import EXPERIMENTS

    for name in ("qmix_paper_scale", "qmix_paper_scale_mine_floor"):
        experiment, frames_done = results / name, {}
        for run in plan_runs(EXPERIMENTS[name][1], ",".join(map(str, seeds))):
            frames_done[run.key] = 600
            folder = experiment / "runs" / f"{run.index:03d}"
            (folder / ".hydra").mkdir(parents=True)
            given = [*EXPERIMENTS[name][1][run.group], f"seed={run.key.rsplit('seed=', 1)[1]}"]
            (folder / ".hydra" / "overrides.yaml").write_text("".join(f"- {item}\n" for item in given))
            final = 10.0 + run.index if "pmic.enabled=True" in run.key else 2.0 + run.index % 3
            (folder / "summary.json").write_text(json.dumps({"frames": 600, "final_eval_return": final}))
            curve = folder / "logs" / "qmix_pmic" / "scalars" / "eval" / "return.csv"
            curve.parent.mkdir(parents=True)
            curve.write_text(f"0,0.0\n600,{final}\n")
        meta = {"frames_per_run": 600, "milestone_frames": 300, "seeds": "0", "frames_done": frames_done}
        (experiment / "experiment.json").write_text(json.dumps(meta))


def test_p5s_arms_match_mine_bonus_floor_null_as_hydra_writes_it_and_tell_the_secondary_arm_apart(tmp_path):
    from reproduction.results_data import arm_runs
    from reproduction.results_statistics import PREREGISTERED

    results = tmp_path / "results"
    _p5_folders(results, [0, 1, 2, 3, 4, 7, 8, 9, 10, 11])
    overrides = (results / "qmix_paper_scale" / "runs" / "010" / ".hydra" / "overrides.yaml").read_text()
    assert "- pmic.mine_bonus_floor=null\n" in overrides  # as given, as Hydra writes it
    entries = {entry.key: entry for entry in PREREGISTERED}
    pmic, qmix = (arm_runs(results, arm) for arm in (entries["P5"].a, entries["P5"].b))
    assert (sorted(pmic[0]), pmic[1]) == ([0, 1, 2, 3, 4, 7, 8, 9, 10, 11], 10)
    assert (sorted(qmix[0]), qmix[1]) == ([0, 1, 2, 3, 4, 7, 8, 9, 10, 11], 10)
    assert all("mine_bonus_floor=null" in (run["dir"] / ".hydra" / "overrides.yaml").read_text()
               for run in pmic[0].values())  # fmt: skip
    floor, against = (arm_runs(results, arm) for arm in (entries["P5b"].a, entries["P5b"].b))
    assert (sorted(floor[0]), floor[1]) == ([0, 1, 2, 3, 4], 5)  # seeds 0-4 of qmix_paper_scale_mine_floor
    assert (sorted(against[0]), against[1]) == ([0, 1, 2, 3, 4], 5)  # P5's PMIC arm on the same seeds
    assert all("qmix_paper_scale_mine_floor" in str(run["dir"]) for run in floor[0].values())
    assert all("mine_bonus_floor=null" in (run["dir"] / ".hydra" / "overrides.yaml").read_text()
               for run in against[0].values())  # fmt: skip


def test_the_third_campaign_gets_its_own_family_on_the_page_and_p5s_secondary_arm_none(tmp_path):
    from reproduction.results_page import p_value

    results = tmp_path / "results"
    _p5_folders(results, [0, 1, 2, 3, 4, 7, 8, 9, 10, 11])
    _campaign(results, {"True": PMIC, "False": MADDPG}, planned_seeds=4)  # P1 finished too
    text = _full_page(tmp_path)
    pmic = [10.0 + i for i in range(10, 20)]  # the PMIC group's runs are planned after the QMIX group's
    qmix = [2.0 + i % 3 for i in range(10)]
    p5 = compare(pmic, qmix)
    adjusted = holm([p5.p_welch, 1.0, 1.0])[0]
    assert (
        f"Holm-adjusted Welch p {p_value(adjusted)} in its family, the third campaign (P4, P5, P6); "
        f"difference {p5.difference})." in _section(text, "P5")
    )
    p1 = holm([compare(PMIC, MADDPG).p_welch, 1.0, 1.0])[0]  # P5 moves nothing in P1's family
    assert f"Holm-adjusted Welch p {p_value(p1)} in its family, the second campaign (P1, P2, P3)" in _section(
        text, "P1"
    )
    floor = _section(text, "P5b")
    secondary = compare([10.0 + i for i in range(5)], [10.0 + i for i in range(10, 15)])
    assert f"(Welch p {p_value(secondary.p_welch)} (secondary, unadjusted); difference" in floor
    assert "Holm" not in floor and "Entry (`## P5.`): commit " in floor
    assert f"| secondary | PMIC-QMIX, MINE floored at 0 5 / PMIC-QMIX 5 | {secondary.mean_a} / " in floor
    for key in ("P4", "P6"):
        assert "(none planned yet). No verdict yet." in _section(text, key)


def test_p4s_secondary_pools_p2s_seeds_with_its_own(tmp_path):
    from reproduction.results_page import p_value

    results = tmp_path / "results"
    p2 = {"pmic.enabled=True": [30.0, 20.0, 45.0, 25.0, 35.0], "pmic.enabled=False": [17.0, 15.0, 20.0, 19.0, 18.0]}
    p4 = {"pmic.enabled=True": [28.0, 22.0, 31.0], "pmic.enabled=False": [21.0, 16.0, 24.0]}
    _folder(results, "predator_prey_12", p2)
    _folder(results, "predator_prey_12_confirm", p4, seeds=[5, 6, 7])
    text = _full_page(tmp_path)
    section = _section(text, "P4")
    own = compare(p4["pmic.enabled=True"], p4["pmic.enabled=False"])
    assert f"Holm-adjusted Welch p {p_value(holm([own.p_welch, 1, 1])[0])} in its family, the third campaign" in section
    pooled = compare(
        p2["pmic.enabled=True"] + p4["pmic.enabled=True"], p2["pmic.enabled=False"] + p4["pmic.enabled=False"]
    )
    assert (
        f"| secondary (pooled: P2's seeds 0-4 and these, seeds 0-7) | PMIC-MADDPG 8 / MADDPG 8 | {pooled.mean_a} / "
        f"{pooled.mean_b} |" in section
    )
    assert f"| {p_value(pooled.p_mann_whitney)} (post hoc) |" in section  # S4 is on the primary row only
    # P2's verdict is its own seeds' and family's
    own2 = compare(p2["pmic.enabled=True"], p2["pmic.enabled=False"])
    assert f"Holm-adjusted Welch p {p_value(holm([1, own2.p_welch, 1])[1])} in its family, the second" in (
        _section(text, "P2")
    )


def test_p1s_caveat_gives_the_new_seeds_alone_and_holm_with_that_p_in_p1s_place(tmp_path):
    from reproduction.results_page import p_value

    pmic, maddpg = [10.0, 6.0, 12.5, 8.0, 9.0, 14.0, 7.5], [1.0, 4.0, 2.5, 5.0, 3.0, 6.0, 2.0]
    _campaign(tmp_path / "results", {"True": pmic, "False": maddpg}, planned_seeds=7)
    section = _section(_full_page(tmp_path), "P1")
    new = compare(pmic[5:], maddpg[5:])
    assert (
        f"Caveat: seeds 0-4 were reused after their result had been seen, as the entry declared. On the 2 new seeds "
        f"alone (5-6, S1) the difference is {new.difference.estimate:.2f}, Welch p {p_value(new.p_welch)}; with that "
        f"p in P1's place, Holm over the second campaign (P1, P2, P3) gives {p_value(holm([new.p_welch, 1, 1])[0])}."
    ) in section


def test_p1s_caveat_on_the_committed_runs():
    from reproduction.results_data import arm_runs
    from reproduction.results_page import ResultsPage
    from reproduction.results_statistics import PREREGISTERED, finished_comparisons

    results = ROOT / "benchmarks" / "results"
    read = {entry.key: (arm_runs(results, entry.a), arm_runs(results, entry.b)) for entry in PREREGISTERED}
    finished = finished_comparisons(read)
    p1 = PREREGISTERED[0]
    (line,) = ResultsPage(results, ROOT / "docs" / "RESULTS.md").reused_seeds_lines(p1, *finished["P1"], finished)
    # issue 48's figures: on the ten new seeds 11.78, p 0.056; Holm over P1-P3 with it in P1's place 0.168
    assert "On the 10 new seeds alone (5-14, S1) the difference is 11.78, Welch p 0.056;" in line
    assert line.endswith("Holm over the second campaign (P1, P2, P3) gives 0.168.")


def test_each_verdict_names_its_entrys_commit_and_every_amendments(tmp_path):
    from reproduction.results_data import entry_commits

    repo = tmp_path / "repo"
    (repo / "docs").mkdir(parents=True)
    page = repo / "docs" / "preregistration.md"

    def commit(text: str, message: str) -> str:
        page.write_text(text)
        for args in (["add", "docs/preregistration.md"], ["commit", "-q", "-m", message]):
            subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)
        return subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()[:7]  # fmt: skip

    subprocess.run(["git", "-C", str(repo), "init", "-q"], check=True)
    for key, value in (("user.name", "t"), ("user.email", "t@example.org")):
        subprocess.run(["git", "-C", str(repo), "config", key, value], check=True)
    entry = "# Pre-registration\n\n## P9. A test (primary)\n\nFixed.\n"
    first = commit(entry, "P9")
    later = entry + "\nAmendment, 2027-01-02, before its runs: one\nline more.\n\n## P10. Another\n\nFixed.\n"
    second = commit(later, "P9's amendment, P10")
    third = commit(later.replace("Fixed.\n", "Fixed, reworded.\n"), "a reword that adds no amendment")
    assert third != second
    assert entry_commits(repo, "## P9.") == (first, [("2027-01-02", second)])
    assert entry_commits(repo, "## P10.") == (second, [])
    assert entry_commits(repo, "## P11.") == (None, [])
    # the page's: P2's entry and its two amendments, from this repository's history
    from reproduction.results_page import ResultsPage
    from reproduction.results_statistics import PREREGISTERED

    lines = ResultsPage(tmp_path, tmp_path / "RESULTS.md").commit_lines(PREREGISTERED[1])
    assert lines == ["Entry: commit f926598; amendments: 826d622 (2026-12-18), 62a4a91 (2026-12-24)."]


def test_the_s5_table_gives_each_arms_return_and_the_terms_from_the_runs_that_logged_them(tmp_path):
    results = tmp_path / "results"
    _campaign(results, {"True": PMIC, "False": MADDPG}, planned_seeds=4)
    for run in sorted((results / "predator_prey" / "runs").glob("*")):
        pmic = "pmic.enabled=True" in (run / ".hydra" / "overrides.yaml").read_text()
        seed = int(next(line for line in (run / ".hydra" / "overrides.yaml").read_text().splitlines()
                        if "seed=" in line).split("=")[1])  # fmt: skip
        (run / ".hydra" / "config.yaml").write_text(f"pmic:\n  enabled: {str(pmic).lower()}\nenv:\n  max_steps: 25\n")
        train = run / "logs" / "maddpg_pmic" / "scalars" / "train"
        train.mkdir(parents=True)
        (train / "return.csv").write_text(f"0,0.0\n500,{20.0 + seed if pmic else 10.0}\n")  # last fifth: >= 400
        if pmic:
            (train / "pmic_bonus.csv").write_text("0,0.0\n500,-0.2\n")  # -5 per episode
            if seed >= 2:  # seeds 2 and 3 logged the terms
                (train / "pmic_bonus_mine_per_episode.csv").write_text("0,0.0\n500,-1.0\n")
                (train / "pmic_bonus_club_per_episode.csv").write_text("0,0.0\n500,-4.0\n")
    section = _section(_full_page(tmp_path), "P1")
    assert "Secondary (S5), descriptive: per arm" in section
    assert "| PMIC-MADDPG | 4 | 21.50 | -5.00 | -1.00 | -4.00 | 2 of 4: runs 002-003 (seeds 2-3) |" in section
    assert "| MADDPG | 4 | 10.00 | none (PMIC off) | - | - | - |" in section


def test_compact_resumes_are_counted_per_arm(tmp_path):
    from reproduction.results_page import campaign_line

    results = tmp_path / "results"
    _campaign(results, {"True": PMIC, "False": MADDPG}, planned_seeds=4)
    folder = results / "predator_prey"
    meta = json.loads((folder / "experiment.json").read_text()) | {"runs_planned": 8, "runs_finished": 8}
    (folder / "experiment.json").write_text(json.dumps(meta))
    for run in sorted(folder.glob("runs/*"))[:3]:  # three of PMIC-MADDPG's runs moved machines at 300 frames
        summary = json.loads((run / "summary.json").read_text())
        summary["compact_resumes"] = [{"frames": 300, "refilled_transitions": 300, "seconds": 1.0}]
        (run / "summary.json").write_text(json.dumps(summary))
    line = campaign_line(folder)
    assert (
        "Finished runs resumed from compact state (main replay refilled, see docs/reproducing.md), per arm: "
        "PMIC-MADDPG 3 of 4 (at 300 frames), MADDPG 0 of 4; on other code (`--force-resume`): PMIC-MADDPG 0, "
        "MADDPG 0."
    ) in line
    section = _section(_full_page(tmp_path), "P1")
    assert "per arm: PMIC-MADDPG 3 of 4 (at 300 frames), MADDPG 0 of 4;" in section


def test_the_ablations_last_fifth_row_and_their_mann_whitney_p_are_post_hoc(tmp_path):
    from reproduction.results_page import late_evaluation_lines, p_value

    results = tmp_path / "results"
    _folder(results, "predator_prey", {"pmic.enabled=True": [40.0, 35.0, 45.0, 38.0, 42.0]})
    _folder(results, "ablations", {"pmic.beta=0": [20.0, 30.0, 25.0, 28.0, 22.0]})
    section = _section(_full_page(tmp_path), "A1")
    result = compare([20.0, 30.0, 25.0, 28.0, 22.0], [40.0, 35.0, 45.0, 38.0, 42.0])
    assert f"(Welch p {p_value(result.p_welch)} (secondary, unadjusted);" in section
    assert f"| {p_value(result.p_mann_whitney)} (post hoc) |" in section  # the ablations' entry names no S4
    assert "| post hoc (not in the entry): mean of the last fifth's evaluations | 5 / 5 |" in section  # nor S2
    folder = results / "ablations"
    text = "\n".join(late_evaluation_lines(folder, json.loads((folder / "experiment.json").read_text())))
    assert "This is not the last fifth's row of A1, A2, A3 (above, post hoc there too" in text
    assert "pre-registered S2" not in text
