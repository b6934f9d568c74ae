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
