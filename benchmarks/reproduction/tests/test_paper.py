"""The paper's experiments (``reproduction.paper``): what a reused comparison may mix."""

from reproduction.paper import EXPERIMENTS, REUSE


def _env(experiment: str) -> str:
    fixed = EXPERIMENTS[experiment][0]
    return next(item.partition("=")[2] for item in fixed if item.startswith("env="))


def test_an_experiment_reusing_runs_trains_on_the_environment_of_the_runs_it_reuses():
    for experiment, reused in REUSE.items():
        for other in reused:
            assert _env(experiment) == _env(other), (experiment, other)


def test_the_ablations_default_to_the_budget_of_the_campaign_whose_runs_they_reuse():
    (reused,) = REUSE["ablations"]
    assert EXPERIMENTS["ablations"][2] == EXPERIMENTS[reused][2] == 4_000_000


def test_the_no_tuning_experiments_run_what_n1s_entry_fixed_at_the_budget_of_the_runs_they_reuse():
    import re
    from pathlib import Path

    entry = Path(__file__).resolve().parents[3].joinpath("docs", "preregistration.md").read_text()
    n1 = entry[entry.index("## N1.") :]
    fixed = re.search(r'"no tuning": `([^`]+)`', n1.replace("\n    ", " "))
    assert fixed is not None
    budgets = {"cooperative_navigation": 4_000_000, "predator_prey": 4_000_000, "wildlife_rescue": 1_000_000}
    for task, frames in budgets.items():
        name = f"no_tuning_{task}"
        assert REUSE[name] == [task]
        assert EXPERIMENTS[name][2] == EXPERIMENTS[task][2] == frames, name
        assert EXPERIMENTS[name][1]["no_tuning"] == fixed.group(1).split(), name
    ties = re.search(r"tie rule alone on Wildlife Rescue \(`([^`]+)`", n1.replace("\n  ", " "))
    assert ties is not None
    assert EXPERIMENTS["no_tuning_wildlife_rescue"][1]["ties_only"] == ties.group(1).split()
