"""Seed sweeps through hydra-submitit-launcher, the aggregate and the results page on runs with known answers."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]


def _aggregate():
    from reproduction import aggregate

    return aggregate


def write_results(*argv) -> None:
    """``python benchmarks/write_results.py ARGV`` as a user runs it."""
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "write_results.py"), *argv],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]


def _fake_run(folder: Path, overrides: list[str], returns: list[float], random_return=None, **final) -> None:
    """A run folder as the examples write it: overrides, the eval curve every 100 frames, the summary."""
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "overrides.yaml").write_text("".join(f"- {item}\n" for item in overrides))
    scalars = folder / "logs" / "maddpg_pmic" / "scalars" / "eval"
    scalars.mkdir(parents=True)
    (scalars / "return.csv").write_text("".join(f"{100 * i},{value}\n" for i, value in enumerate(returns)))
    summary = {
        "final_eval_return": returns[-1],
        "random_return": random_return,
        **{f"final_eval_{key}": value for key, value in final.items()},
    }
    (folder / "summary.json").write_text(json.dumps(summary))


@pytest.fixture
def sweep(tmp_path):
    """Two configurations of five seeds: constant curves of 1 (PMIC off), and seeds ending at 0..4 (on)."""
    for seed in range(5):
        _fake_run(
            tmp_path / str(seed),
            [f"seed={seed}", "pmic.enabled=False", "hydra/launcher=local", "env=x"],
            [0.0, 1.0, 1.0],
            cat_cat=1.0,
            other=0.0,
        )
        _fake_run(
            tmp_path / str(5 + seed),
            [f"seed={seed}", "pmic.enabled=True", "env=x"],
            [0.0, float(seed), float(seed)],
            cat_cat=seed / 4,
            other=1 - seed / 4,
        )
    return tmp_path


def test_runs_are_grouped_by_their_overrides_without_the_seed(sweep):
    runs = _aggregate().collect(sweep)
    assert sorted(runs) == ["pmic.enabled=False", "pmic.enabled=True"]
    assert all(len(members) == 5 for members in runs.values())


def test_one_configuration_alone_is_named_by_its_method_overrides(tmp_path):
    for seed in range(3):  # a campaign's MADDPG group alone: every override shared but the seed
        _fake_run(tmp_path / str(seed), [f"seed={seed}", "pmic.enabled=False", "env=x"], [0.0, 1.0])
    assert list(_aggregate().collect(tmp_path)) == ["pmic.enabled=False"]
    for seed in range(2):
        _fake_run(tmp_path / "other" / str(seed), [f"seed={seed}", "env=x"], [0.0, 1.0])
    assert list(_aggregate().collect(tmp_path / "other")) == ["defaults"]  # no override says the method


def test_final_table_has_the_known_means_iqms_and_intervals(sweep, tmp_path):
    out = tmp_path / "out"
    table = {row["configuration"]: row for row in _aggregate().main([str(sweep), "--out", str(out)])}
    off, on = table["pmic.enabled=False"], table["pmic.enabled=True"]
    assert off["final_mean"] == off["final_iqm"] == off["final_mean_ci_low"] == off["final_mean_ci_high"] == 1.0
    assert on["final_mean"] == 2.0
    assert on["final_iqm"] == 2.0  # the middle runs 1, 2, 3
    assert 0.0 <= on["final_mean_ci_low"] < 2.0 < on["final_mean_ci_high"] <= 4.0
    assert on["final_iqm_ci_low"] <= 2.0 <= on["final_iqm_ci_high"]
    assert off["cat_cat"] == 1.0 and on["cat_cat"] == 0.5 and on["other"] == 0.5
    assert 0.0 <= on["cat_cat_ci_low"] < 0.5 < on["cat_cat_ci_high"] <= 1.0
    for name in ("curves.csv", "final.csv", "final.md", "curves.png"):
        assert (out / name).stat().st_size > 0
    assert "| pmic.enabled=True | 5 | 2.00 [" in (out / "final.md").read_text()


def test_curves_have_the_mean_and_a_band_at_every_common_point(sweep, tmp_path):
    _aggregate().main([str(sweep), "--out", str(tmp_path / "out")])
    rows = list(csv.DictReader((tmp_path / "out" / "curves.csv").open()))
    on = [row for row in rows if row["configuration"] == "pmic.enabled=True"]
    assert [int(row["frames"]) for row in on] == [0, 100, 200]
    assert [float(row["mean"]) for row in on] == [0.0, 2.0, 2.0]
    assert float(on[0]["ci_low"]) == float(on[0]["ci_high"]) == 0.0  # every seed starts at 0
    assert float(on[1]["ci_low"]) < 2.0 < float(on[1]["ci_high"])


def test_a_folder_without_runs_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no run with a summary.json"):
        _aggregate().main([str(tmp_path)])


def test_a_local_sweep_of_two_seeds_runs_and_aggregates(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("rliable")
    sweep_dir = tmp_path / "sweep"
    command = [
        sys.executable,
        str(ROOT / "examples" / "maddpg_pmic.py"),
        "-m",
        "seed=0,1",
        "hydra/launcher=local",
        "env.num_envs=4",
        "collector.frames_per_batch=200",
        "train.batch_size=64",
        "train.replay_size=2000",
        "train.warmup_frames=0",
        "pmic.warmup_transitions=0",
        "pmic.positive_capacity=100",
        "pmic.negative_capacity=100",
        "pmic.batch_size=64",
        "eval.episodes=2",
        "eval.interval_frames=200",
        "checkpoint.enabled=false",
        "total_frames=400",
        f"hydra.sweep.dir={sweep_dir}",
    ]
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=600, cwd=tmp_path, env={**os.environ, "HYDRA_FULL_ERROR": "1"}
    )
    assert result.returncode == 0, result.stderr[-3000:]
    summaries = sorted(sweep_dir.glob("*/summary.json"))
    assert len(summaries) == 2
    assert sorted(json.loads(p.read_text())["frames"] for p in summaries) == [400, 400]
    assert (sweep_dir / ".submitit").is_dir()  # the jobs went through submitit
    table = _aggregate().main([str(sweep_dir)])
    assert [row["seeds"] for row in table] == [2]
    assert np.isfinite(table[0]["final_mean"])


def test_results_page_is_written_from_the_files(sweep, tmp_path):
    results = tmp_path / "results"
    experiment = results / "cooperative_navigation"
    _aggregate().main([str(sweep), "--out", str(experiment)])
    (experiment / "experiment.json").write_text(
        json.dumps(
            {
                "frames_per_run": 300,
                "seeds": "0,1,2,3,4",
                "runs": 10,
                "launcher": "local",
                "wall_seconds": 60.0,
                "commands": ["python benchmarks/reproduce.py cooperative_navigation"],
            }
        )
    )
    page = tmp_path / "docs" / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    text = page.read_text()
    assert "| PMIC-MADDPG | 5 | 2.00 [" in text and "| MADDPG | 5 | 1.00 [1.00, 1.00]" in text
    assert "PMIC-MADDPG's final mean (2.00) is higher than MADDPG's (1.00)" in text
    assert "Not yet run: `python benchmarks/reproduce.py wildlife_rescue`" in text
    assert "![learning curves](../results/cooperative_navigation/curves.png)" in text
    assert "these sweeps give each run 300 frames (the tables above), 1 min of wall time for 1 experiment " in text
    assert (
        "Pairs of configurations whose 95% bootstrap intervals do not overlap (a description; the pre-registered "
        "comparisons above give the verdicts): none. No comparison is separated" in text
    )

    # a second experiment whose configurations are separated, both above the random policy's 0
    pp_sweep = results / "predator_prey" / "runs"  # where reproduce.py keeps the run data
    for seed in range(5):
        _fake_run(pp_sweep / str(seed), [f"seed={seed}", "pmic.enabled=False"], [0.0, 1.0], random_return=0.0)
        _fake_run(pp_sweep / str(5 + seed), [f"seed={seed}", "pmic.enabled=True"], [0.0, 5.0], random_return=0.5)
        # PMIC's training logs: a bonus of -1 per step late in training (-2 early), 25-step episodes
        run = pp_sweep / str(5 + seed)
        (run / ".hydra" / "config.yaml").write_text(
            "pmic:\n  enabled: true\n  beta: 0.1\nenv:\n  max_steps: 25\ncollector:\n  frames_per_batch: 3200\n"
        )
        train = run / "logs" / "maddpg_pmic" / "scalars" / "train"
        train.mkdir(parents=True)
        (train / "pmic_bonus.csv").write_text("0,-2.0\n50,-2.0\n90,-1.0\n100,-1.0\n")
        (train / "return.csv").write_text("0,0.0\n100,4.0\n")
        (train / "club_log_var.csv").write_text("0,0.0\n100,-0.5\n600,-0.9\n")  # last fifth: frames >= 480
        # against the authors' at the same frames: -0.1 * 25 * 0.26 = -0.65 at 50k, -2.325 at 100k
        (train / "pmic_bonus_per_episode.csv").write_text(f"48000,{-1.0 - 0.1 * seed}\n99200,-2.0\n")
        (train / "mi_club.csv").write_text("48000,0.5\n99200,0.8\n")
        # the bonus's two terms per episode: last fifth (frames >= 79,360) -1 and -24
        (train / "pmic_bonus_mine_per_episode.csv").write_text("48000,0.5\n99200,-1.0\n")
        (train / "pmic_bonus_club_per_episode.csv").write_text("48000,-2.0\n99200,-24.0\n")
    _aggregate().main([str(pp_sweep), "--out", str(results / "predator_prey")])
    (results / "predator_prey" / "experiment.json").write_text(
        json.dumps(
            {
                "frames_per_run": 600,
                "seeds": "0,1,2,3,4",
                "runs": 10,
                "launcher": "local",
                "wall_seconds": 120.0,
                "commands": ["python benchmarks/reproduce.py predator_prey"],
            }
        )
    )
    write_results("--results", str(results), "--out", str(page))
    text = page.read_text()
    assert "each run 300 or 600 frames (the tables above), 3 min of wall time for 2 experiments " in text
    assert "entirely above the random policy's mean: MADDPG on predator_prey, PMIC-MADDPG on predator_prey. " in text
    assert (
        "mean return 0.25 over the 10 runs (per configuration: MADDPG 0.00, PMIC-MADDPG 0.50; each run draws "
        "its own random actions). Final return clearly above it" in text
    )
    assert "verdicts): MADDPG vs PMIC-MADDPG on predator_prey." in text
    assert "No comparison is separated" not in text
    # last fifth of each CSV: bonus, MINE's term, CLUB's term, return, CLUB's log-variance, MINE on D+, CLUB on D-
    assert "| PMIC-MADDPG | 5 | -25.00 | -1.00 | -24.00 | 4.00 | -0.90 | n/a | 0.80 |" in text
    assert "MINE's term lowers the reward" not in text  # no MINE on D+ logged, so nothing to set it against
    # our CLUB per sample on the sampled batch: -(CLUB's term per episode) / (beta x 25): 2 / 2.5 and 24 / 2.5
    assert "| 50000 | 0.26 | -0.65 | 0.80 [0.80, 0.80] | -1.20 [-1.40, -1.00] | 1.85 | yes |" in text
    assert "| 100000 | 0.93 | -2.33 | 9.60 [9.60, 9.60] | -2.00 [-2.00, -2.00] | 0.86 | yes |" in text
    assert "| 75000 |" not in text  # no batch of ours within 3200 frames of it
    # CLUB's log-variance at fifths of the 600 frames: the logged value nearest to 120, 240, ... 600
    assert "| predator_prey | 5 | -0.500 | -0.500 | -0.900 | -0.900 | -0.900 |" in text
    # these fake runs' configs have no log_var_bound: made with the old defaults, and said so
    assert (
        "outweighs the training return over the last fifth of training: with the old defaults, PMIC-MADDPG "
        "on predator_prey (-25.0 against 4.0): there CLUB's log-variance range of (-5, 5)" in text
    )


def test_the_authors_scale_table_sets_our_club_on_the_sampled_batch_beside_theirs(tmp_path):
    from reproduction.results_page import authors_scale_table

    folder = tmp_path / "predator_prey_12"
    for index, (weights, term) in enumerate([("nats", -5.0), ("nats", -7.5), ("nats", None), ("reward_scale", -1.0)]):
        run = folder / "runs" / f"{index:03d}"
        _fake_run(run, [f"seed={index}", "pmic.enabled=True"], [0.0, 1.0])
        (run / ".hydra" / "config.yaml").write_text(
            f"pmic:\n  enabled: true\n  beta: 0.1\n  weights: {weights}\nenv:\n  max_steps: 25\n"
            "collector:\n  frames_per_batch: 3200\n"
        )
        train = run / "logs" / "maddpg_pmic" / "scalars" / "train"
        train.mkdir(parents=True)
        (train / "pmic_bonus_per_episode.csv").write_text("48000,-5.0\n51200,-6.0\n")
        (train / "mi_club.csv").write_text("48000,0.1\n")  # CLUB on D-, not the authors' measure: not shown
        if term is not None:  # the nearest batch to 50,000 is 51,200's; 48,000's is farther
            (train / "pmic_bonus_club_per_episode.csv").write_text(f"48000,-100.0\n51200,{term}\n")
    lines = authors_scale_table(folder, "predator_prey_12")
    # 5 / 2.5 = 2.00 and 7.5 / 2.5 = 3.00; the run without the term and the one in reward_scale give none
    assert "| 50000 | 1.88 | -4.70 | 2.50 [2.00, 3.00] | -6.00 [-6.00, -6.00] | 1.28 | yes |" in lines
    assert "from the 2 of them whose CLUB it can be read from (runs 000-001)" in lines[0]
    assert "-term / (beta x episode length), where the weights are in nats" in lines[0]
    for index in (0, 1):
        (folder / "runs" / f"{index:03d}" / ".hydra" / "config.yaml").write_text(
            "pmic:\n  enabled: true\n  beta: 0.1\n  weights: reward_scale\nenv:\n  max_steps: 25\n"
            "collector:\n  frames_per_batch: 3200\n"
        )
    assert "| 50000 | 1.88 | -4.70 | n/a | -6.00 [-6.00, -6.00] | 1.28 | yes |" in authors_scale_table(
        folder, "predator_prey_12"
    )


def test_the_bonus_terms_are_given_only_where_every_run_counted_logged_them(tmp_path):
    from reproduction.results_data import shaping_rows

    runs = tmp_path / "predator_prey" / "runs"
    for seed in range(3):
        run = runs / str(seed)
        _fake_run(run, [f"seed={seed}", "pmic.enabled=True"], [0.0, 1.0])
        (run / ".hydra" / "config.yaml").write_text("pmic:\n  enabled: true\nenv:\n  max_steps: 10\n")
        train = run / "logs" / "maddpg_pmic" / "scalars" / "train"
        train.mkdir(parents=True)
        (train / "pmic_bonus.csv").write_text(f"0,0.0\n100,{-0.1 * (seed + 1)}\n")  # per step: -1, -2, -3 per episode
        (train / "return.csv").write_text("0,0.0\n100,6.0\n")
        (train / "pmic_bonus_mine_per_episode.csv").write_text(f"0,0.0\n100,{0.5 * seed}\n")
        (train / "mi_mine.csv").write_text("0,0.0\n100,1.2\n")
        if seed < 2:  # the third run made before the terms were logged
            (train / "pmic_bonus_club_per_episode.csv").write_text(f"0,0.0\n100,{-1.0 - 2.5 * seed}\n")
    ((configuration, seeds, bonus, ret, *_, mine_term, club_term),) = shaping_rows(tmp_path, "predator_prey")
    assert (configuration, seeds, ret) == ("pmic.enabled=True", 3, 6.0)
    assert bonus == pytest.approx(-2.0)
    assert (mine_term, club_term) == (None, None)  # a mean over two of three runs would not sum to the bonus

    (runs / "2" / "logs" / "maddpg_pmic" / "scalars" / "train" / "pmic_bonus_club_per_episode.csv").write_text(
        "0,0.0\n100,-3.0\n"
    )
    ((*_, mine_term, club_term),) = shaping_rows(tmp_path, "predator_prey")
    assert mine_term == pytest.approx(0.5) and club_term == pytest.approx(-2.5)  # means of (0, .5, 1), (-1, -3.5, -3)
    from reproduction.results_page import shaping_table

    assert not any("MINE's term lowers" in line for line in shaping_table(shaping_rows(tmp_path, "predator_prey")))
    for seed in range(3):  # now MINE's term is negative on the batches while MINE on D+ is 1.2
        (
            runs / str(seed) / "logs" / "maddpg_pmic" / "scalars" / "train" / "pmic_bonus_mine_per_episode.csv"
        ).write_text("0,0.0\n100,-0.5\n")
    lines = shaping_table(shaping_rows(tmp_path, "predator_prey"), "predator_prey")
    assert "| PMIC-MADDPG | 3 | -2.00 | -0.50 | -2.50 | 6.00 | n/a | 1.20 | n/a |" in lines
    assert any(line.startswith("MINE's term lowers the reward here (PMIC-MADDPG):") for line in lines)


# the campaign's folder, or the earlier sweep's kept beside it (write_results.EARLIER)
@pytest.mark.parametrize("folder", ["wildlife_rescue", "wildlife_rescue_192k"])
def test_results_page_says_where_pmic_never_switched_on_and_learned_nothing(tmp_path, folder):
    pytest.importorskip("rliable")
    results = tmp_path / "results"
    runs = results / folder / "runs"
    for seed in range(3):
        _fake_run(
            runs / str(seed),
            [f"seed={seed}", "pmic.enabled=False"],
            [0.0, -1.0],
            random_return=-1.0,
            cat_cat=0.5,
            other=0.5,
        )
        run = runs / str(3 + seed)
        _fake_run(run, [f"seed={seed}", "pmic.enabled=True"], [0.0, 0.0], random_return=-1.0, cat_cat=0.0, other=1.0)
        (run / ".hydra" / "config.yaml").write_text(
            "pmic:\n  enabled: true\n  warmup_transitions: 500\nenv:\n  max_steps: 60\n"
        )
        train, routing = (run / "logs" / "maddpg_pmic" / "scalars" / part for part in ("train", "pmic"))
        train.mkdir(parents=True)
        routing.mkdir(parents=True)
        bonus = "0,0.0\n100,0.0\n" if seed < 2 else "0,0.0\n100,-0.5\n"  # the third run's bonus switched on
        (train / "pmic_bonus.csv").write_text(bonus)
        (routing / "positive_size.csv").write_text(f"100,{60 * (seed + 1)}.0\n")
        (routing / "positive_min_return.csv").write_text(f"100,{6 - 6 * seed}.0\n")
    _aggregate().main([str(runs), "--out", str(results / folder)])
    (results / folder / "experiment.json").write_text(
        json.dumps(
            {
                "frames_per_run": 192_000,
                "seeds": "0,1,2",
                "runs": 6,
                "launcher": "local",
                "wall_seconds": 60.0,
                "commands": ["python benchmarks/reproduce.py wildlife_rescue"],
            }
        )
    )
    page = tmp_path / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    text = page.read_text()
    assert (
        "- **The bonus never switched on in 2 of the 3 PMIC runs**: their logged bonus is 0 throughout. "
        "D+ ended with 60, 120 transitions, below the warm-up of 500 transitions" in text
    )
    assert "its lowest return being 6, 0." in text
    assert "- **Nothing rescued**: every final evaluation episode of every PMIC-MADDPG run ended" in text
    assert "every MADDPG run" not in text
    assert "mean return -1.00 over the 6 runs. Final" in text  # one random mean for both: no per-configuration list
    if folder == "wildlife_rescue_192k":
        assert "## Wildlife Rescue (the paper's Fig. 1c and 1e)\n\nNot yet run:" in text
        assert "## Wildlife Rescue: the 192k-frame sweep before the campaign" in text
        assert "`benchmarks/results/wildlife_rescue_192k/` keeps them (joint-behaviour columns:" in text


def test_a_finished_campaign_also_tables_the_mean_of_its_last_fifth_of_evaluations(tmp_path):
    results = tmp_path / "results"
    experiment = results / "predator_prey"
    runs = experiment / "runs"
    for seed in range(5):  # evaluations every 100 frames to 1000: the last fifth is 800, 900 and 1000
        _fake_run(runs / str(seed), [f"seed={seed}", "pmic.enabled=False"], [0.0] * 8 + [1.0, 2.0, 3.0])
        late = [4.0 + seed, 5.0 + seed, 6.0 + seed]  # run means 5..9
        _fake_run(runs / str(5 + seed), [f"seed={seed}", "pmic.enabled=True"], [9.0] * 8 + late)
    _aggregate().main([str(runs), "--out", str(experiment)])
    meta = {
        "frames_per_run": 1000,
        "milestone_frames": 500,
        "seeds": "0,1,2,3,4",
        "runs": 10,
        "runs_planned": 10,
        "runs_finished": 10,
        "launcher": "local",
        "wall_seconds": 60.0,
        "frames_done": {},
        "invocations": [{}],
        "commands": ["python benchmarks/reproduce.py predator_prey"],
    }
    (experiment / "experiment.json").write_text(json.dumps(meta))
    page = tmp_path / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    section = page.read_text().split("## Predator-Prey, 3 predators")[1].split("\n## ")[0]
    assert "evaluations from 800 frames on (the last fifth)" in section
    assert "| MADDPG | 5 | 3 | 2.00 [2.00, 2.00] |" in section  # every run's mean of 1, 2, 3
    assert "| PMIC-MADDPG | 5 | 3 | 7.00 [" in section  # the mean of 5..9, not the earlier 9s
    assert "On this measure PMIC-MADDPG's and MADDPG's intervals do not overlap." in section


@pytest.mark.parametrize("folder", ["wildlife_rescue", "wildlife_rescue_192k"])
def test_the_estimators_table_comes_from_the_campaign_else_from_the_earlier_sweep_saying_so(tmp_path, folder):
    results = tmp_path / "results"
    (results / folder).mkdir(parents=True)
    rows = ["behaviour,estimator,mean,ci_low,ci_high"]
    rows += [
        f"tiger/tiger,{estimator},{value},{value - 1},{value + 1}" for estimator, value in (("MINE", 2), ("CLUB", 3))
    ]
    (results / folder / "mi_by_behaviour.csv").write_text("\n".join(rows) + "\n")
    page = tmp_path / "docs" / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    section = page.read_text().split("## What the trained estimators say")[1].split("\n## ")[0]
    assert "| tiger/tiger | 2.000 [1.000, 3.000] | 3.000 [2.000, 4.000] |" in section
    assert f"![MI by behaviour](../results/{folder}/mi_by_behaviour.png)" in section
    earlier = "These are the runs of `benchmarks/results/wildlife_rescue_192k/` (the earlier sweep)"
    assert (earlier in section) == (folder == "wildlife_rescue_192k")


@pytest.mark.parametrize("final, verdict", [(-1.0, "does not lie"), (3.0, "lies")])
def test_the_wildlife_gate_says_whether_maddpg_alone_beat_the_random_policy(tmp_path, final, verdict):
    pytest.importorskip("rliable")
    results = tmp_path / "results"
    runs = results / "wildlife_rescue" / "runs"
    for seed in range(3):  # the campaign's MADDPG group alone, the random policy at -0.5
        _fake_run(runs / str(seed), [f"seed={seed}", "pmic.enabled=False"], [0.0, final], random_return=-0.5)
    _aggregate().main([str(runs), "--out", str(results / "wildlife_rescue")])
    meta = {"frames_per_run": 100, "seeds": "0,1,2", "runs": 3, "launcher": "local", "wall_seconds": 60.0}
    (results / "wildlife_rescue" / "experiment.json").write_text(json.dumps({**meta, "commands": ["reproduce"]}))
    page = tmp_path / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    text = page.read_text()
    assert "| MADDPG | 3 |" in text
    assert (
        f"- **The gate** (MADDPG alone first): its final return {verdict} entirely above the random policy's " in text
    )
    assert ("--groups pmic_maddpg,maximise_only" in text) == (verdict == "lies")


def test_the_gate_before_the_calibration_keeps_its_section_and_says_what_came_of_it(tmp_path):
    pytest.importorskip("rliable")
    results = tmp_path / "results"
    folder = results / "wildlife_rescue_uncalibrated"
    for seed in range(3):  # MADDPG alone below the random policy (-0.5): a failed gate
        _fake_run(folder / "runs" / str(seed), [f"seed={seed}", "pmic.enabled=False"], [0.0, -1.0], random_return=-0.5)
    _aggregate().main([str(folder / "runs"), "--out", str(folder)])
    meta = {"frames_per_run": 1_000_000, "seeds": "0,1,2", "runs": 3, "launcher": "local", "wall_seconds": 60.0}
    (folder / "experiment.json").write_text(json.dumps({**meta, "commands": ["reproduce"]}))
    page = tmp_path / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    text = page.read_text()
    assert "## Wildlife Rescue (the paper's Fig. 1c and 1e)\n\nNot yet run:" in text
    section = text.split("## Wildlife Rescue: the 1000k-frame sweep before the calibration")[1].split("\n## ")[0]
    assert "These runs were made before the calibration above, on the scenario's former defaults" in section
    assert "`benchmarks/results/wildlife_rescue_uncalibrated/` keeps them" in section
    assert "its final return does not lie entirely above the random policy's mean (-0.50)" in section
    assert "the gate reran on the calibrated scenario (above)." in section
    assert "--groups pmic_maddpg,maximise_only" not in section


_SETTINGS_CONFIG = """pmic:
  enabled: {enabled}
  alpha: 0.001
  beta: {beta}
  club:
    log_var_bound: 1.0
  mine:
    activate_embeddings: true
exploration:
  noise: ou
  ou_theta: 0.15
  ou_sigma: 0.2
  ou_scale_init: 0.3
  ou_scale_end: 0.0
  annealing_frames: 625000
train:
  tau: 0.001
env:
  max_steps: 60
"""


def test_the_settings_line_names_pmics_weights_and_each_commit_with_the_groups_it_trained(tmp_path):
    pytest.importorskip("rliable")
    results = tmp_path / "results"
    # MADDPG's runs carry the former default beta 0.1 in their configs (PMIC off: never read);
    # the PMIC run's is the one the line reports, the maximise-only run (its own beta=0) is left out
    groups = [("pmic.enabled=False", "false", 0.1), ("pmic.beta=0", "true", 0.0), ("pmic.enabled=True", "true", 0.01)]
    invocations = [
        {"commit": "a" * 40, "groups": ["maddpg"], "wall_seconds": 60.0},
        {"commit": "b" * 40, "groups": ["pmic_maddpg", "maximise_only"], "wall_seconds": 60.0},
    ]
    # Wildlife Rescue's groups at two commits; Predator-Prey's at one (named whole, as before)
    for name, made in [("wildlife_rescue", invocations), ("predator_prey", invocations[:1])]:
        runs = results / name / "runs"
        for index, (override, enabled, beta) in enumerate(groups):
            _fake_run(runs / str(index), ["seed=0", override], [0.0, 1.0], random_return=-0.5)
            config = _SETTINGS_CONFIG.format(enabled=enabled, beta=beta)
            (runs / str(index) / ".hydra" / "config.yaml").write_text(config)
        _aggregate().main([str(runs), "--out", str(results / name)])
        meta = {"frames_per_run": 100, "seeds": "0", "runs": 3, "launcher": "local", "wall_seconds": 120.0}
        meta.update(commit="a" * 40, invocations=made, commands=["reproduce"])
        (results / name / "experiment.json").write_text(json.dumps(meta))
    page = tmp_path / "RESULTS.md"
    write_results("--results", str(results), "--out", str(page))
    text = page.read_text()
    assert (
        "- Settings (the defaults of their commit; commits aaaaaaa (maddpg), bbbbbbb (pmic_maddpg, maximise_only)): "
        "PMIC alpha 0.001, beta 0.01, CLUB log-variance in (-1.0, 1.0)" in text
    )
    assert f"- Settings (the defaults of their commit; commit {'a' * 40}): PMIC alpha 0.001, beta 0.01," in text
    # the groups trained by separate invocations: each one's command
    assert (
        "- Commands, one per group of runs: `python benchmarks/reproduce.py wildlife_rescue --seeds 0 --frames 100 "
        "--groups maddpg`, then `python benchmarks/reproduce.py wildlife_rescue --seeds 0 --frames 100 "
        "--groups pmic_maddpg,maximise_only`" in text
    )
    assert "- Command: `reproduce`" in text  # one group set: the recorded command
