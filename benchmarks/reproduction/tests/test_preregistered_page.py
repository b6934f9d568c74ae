"""docs/RESULTS.md's pre-registered comparisons: a verdict by the fixed test only once every planned run finished."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("scipy")

from reproduction.statistics import compare, holm  # noqa: E402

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


def test_a_finished_primary_comparison_gets_its_verdict_from_holm_over_the_three(tmp_path):
    _campaign(tmp_path / "results", {"True": PMIC, "False": MADDPG}, planned_seeds=4)
    section = _page(tmp_path)
    result = compare(PMIC, MADDPG)
    adjusted = holm([result.p_welch, 1.0, 1.0])[0]  # P2 and P3 have not run: they enter at p = 1
    assert adjusted == pytest.approx(3 * result.p_welch) and adjusted < 0.05
    assert f"**Verdict: PMIC better** (Holm-adjusted Welch p {adjusted:.3f}; difference {result.difference})." in (
        section
    )
    assert (
        f"| primary | PMIC-MADDPG 4 / MADDPG 4 | {result.mean_a} / {result.mean_b} | {result.bootstrap_a} / "
        f"{result.bootstrap_b} | {result.difference} | {result.difference_bootstrap} |"
    ) in section
    late = compare([v - 0.5 for v in PMIC], [v - 0.5 for v in MADDPG])  # the mean of the 500- and 600-frame ones
    assert (
        f"| secondary (S2): mean of the last fifth's evaluations | 4 / 4 | {late.mean_a} / {late.mean_b} |" in section
    )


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
