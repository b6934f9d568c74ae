"""The paper's experiments as override sets of examples/maddpg_pmic.py (what ``benchmarks/reproduce.py`` runs).

Each experiment is ``(fixed overrides, {group: overrides swept or set}, default frames per
run, title)``: ``benchmarks/reproduce.py EXPERIMENT`` runs one Hydra sweep per group over
the seeds, with the fixed overrides on every run. :data:`REUSE` names the experiments whose
runs another experiment's aggregate includes (the full method and MADDPG, run once).

The default frames per run are the paper's budgets where this machine can reach them (4M on
Predator-Prey 3 and Cooperative Navigation, 6M on Predator-Prey 24), the campaign plan's
otherwise (docs/reproducing.md); ``--frames`` sets another.
"""

from __future__ import annotations

__all__ = [
    "ENTRIES",
    "EXAMPLE",
    "EXPERIMENTS",
    "METHODS",
    "NO_TUNING",
    "PAPER_SCALE_QMIX",
    "REUSE",
    "example_of",
    "method_name",
]

#: experiment -> (fixed overrides, {group: overrides swept or set}, default frames, title)
EXPERIMENTS = {
    "wildlife_rescue": (
        ["env=wildlife_rescue"],
        # one group per method, so that MADDPG can be run alone first (the campaign's gate:
        # ``--groups maddpg``) and the other two added at the same budget
        {"maddpg": ["pmic.enabled=false"], "pmic_maddpg": ["pmic.enabled=true"], "maximise_only": ["pmic.beta=0"]},
        1_000_000,
        "Wildlife Rescue: MADDPG, PMIC-MADDPG, maximise-only (beta=0)",
    ),
    "cooperative_navigation": (
        ["env=cooperative_navigation"],
        {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
        4_000_000,
        "Cooperative Navigation (paper's reward): MADDPG vs PMIC-MADDPG",
    ),
    "predator_prey": (
        ["env=predator_prey"],
        {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
        4_000_000,
        "Predator-Prey, 3 predators: MADDPG vs PMIC-MADDPG",
    ),
    **{
        f"predator_prey_{n}": (
            [f"env=predator_prey_{n}"],
            {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
            frames,
            f"Predator-Prey, {n} predators: MADDPG vs PMIC-MADDPG",
        )
        for n, frames in ((6, 2_000_000), (12, 2_000_000), (24, 6_000_000))
    },
    **{
        f"halfcheetah_{layout}": (
            [f"env=halfcheetah_{layout}"],
            {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
            50_000,
            f"MA-MuJoCo HalfCheetah {layout}: MADDPG vs PMIC-MADDPG",
        )
        for layout in ("6x1", "2x3")
    },
    "exploration": (
        ["env=predator_prey", "pmic.enabled=false"],
        {"maddpg_gaussian": ["exploration.noise=gaussian", "exploration.annealing_frames=500000"]},
        480_000,
        "Predator-Prey, 3 predators, MADDPG: OU noise (the authors', default) vs Gaussian 0.5 -> 0.05",
    ),
    # on the task where PMIC separated most from MADDPG (the late-evaluation measure): Predator-Prey 3, at
    # the budget of its campaign, whose full-method and MADDPG runs these rows reuse
    "ablations": (
        ["env=predator_prey"],
        {
            "without_du_pcb": ["pmic.dual_buffer=false"],
            "minimise_only": ["pmic.alpha=0"],
            "maximise_only": ["pmic.beta=0"],
        },
        4_000_000,
        "Ablations on Predator-Prey, 3 predators: w/o Du-PCB, minimise-only, maximise-only, full",
    ),
}
#: experiments whose runs an experiment's aggregate includes (the full method and MADDPG, run once)
REUSE = {"ablations": ["predator_prey"], "exploration": ["predator_prey"]}

EXPERIMENTS.update(
    {
        # docs/preregistration.md, P3: QMIX alone must beat the random policy before PMIC-QMIX is compared with it
        "qmix_gate": (
            ["env=predator_prey", "pmic.enabled=false"],
            {"qmix": []},
            500_000,
            "Predator-Prey 3 with discrete moves, QMIX alone: the gate before PMIC-QMIX against QMIX",
        ),
        "qmix_predator_prey": (
            ["env=predator_prey"],
            {"qmix_and_pmic": ["pmic.enabled=true,false"]},
            2_000_000,
            "Predator-Prey 3 with discrete moves: QMIX vs PMIC-QMIX",
        ),
    }
)
#: docs/preregistration.md, N1: "PMIC, no tuning", the setting N0 froze (the weights in the task reward's
#: scale, ties entering D+), on each of three tasks; the reproduction's weights and MADDPG are the committed
#: campaigns' seeds 0-4 (reused where ``benchmarks/same_results.py`` shows their code's logs identical)
NO_TUNING = [
    "pmic.enabled=true",
    "pmic.weights=reward_scale",
    "pmic.alpha=0.1",
    "pmic.beta=0.1",
    "pmic.positive_ties=replace_oldest",
]
EXPERIMENTS.update(
    {
        "no_tuning_cooperative_navigation": (
            ["env=cooperative_navigation"],
            {"no_tuning": NO_TUNING},
            4_000_000,
            "Cooperative Navigation: PMIC, no tuning (N1)",
        ),
        "no_tuning_predator_prey": (
            ["env=predator_prey"],
            {"no_tuning": NO_TUNING},
            4_000_000,
            "Predator-Prey, 3 predators: PMIC, no tuning (N1)",
        ),
        "no_tuning_wildlife_rescue": (
            ["env=wildlife_rescue"],
            # beside N1, secondary: the tie rule alone, with the reproduction's weights
            {"no_tuning": NO_TUNING, "ties_only": ["pmic.enabled=true", "pmic.positive_ties=replace_oldest"]},
            1_000_000,
            "Wildlife Rescue: PMIC, no tuning (N1), and the tie rule alone",
        ),
    }
)
REUSE.update({f"no_tuning_{task}": [task] for task in ("cooperative_navigation", "predator_prey", "wildlife_rescue")})
#: docs/preregistration.md, the third campaign: P4 (Predator-Prey 12 on new seeds), P5 (PMIC-QMIX at the paper's
#: scale, alpha 0.01 and beta 0.1, and its secondary arm with MINE's value floored at 0 in the bonus) and P6
#: (Predator-Prey 24, the existing ``predator_prey_24``). P5's PMIC arm says ``mine_bonus_floor=null`` (the
#: default, the paper's bonus) so that its runs' overrides tell it from the secondary arm's
PAPER_SCALE_QMIX = ["pmic.enabled=true", "pmic.alpha=0.01", "pmic.beta=0.1"]
EXPERIMENTS.update(
    {
        "predator_prey_12_confirm": (
            ["env=predator_prey_12"],
            {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
            2_000_000,
            "Predator-Prey, 12 predators, new seeds: MADDPG vs PMIC-MADDPG (P4)",
        ),
        "qmix_paper_scale": (
            ["env=predator_prey"],
            {"qmix": ["pmic.enabled=false"], "pmic_qmix": [*PAPER_SCALE_QMIX, "pmic.mine_bonus_floor=null"]},
            2_000_000,
            "Predator-Prey 3 with discrete moves: QMIX vs PMIC-QMIX at alpha 0.01, beta 0.1 (P5)",
        ),
        "qmix_paper_scale_mine_floor": (
            ["env=predator_prey"],
            {"pmic_qmix_mine_floor": [*PAPER_SCALE_QMIX, "pmic.mine_bonus_floor=0"]},
            2_000_000,
            "Predator-Prey 3 with discrete moves: PMIC-QMIX at alpha 0.01, beta 0.1, MINE floored at 0 in the bonus "
            "(P5, secondary)",
        ),
    }
)
#: the pre-registered entry (docs/preregistration.md) each experiment of the third campaign runs for:
#: ``benchmarks/reproduce.py`` trains none of them before main's committed page holds the entry and its run record
ENTRIES = {
    "predator_prey_12_confirm": "P4",
    "qmix_paper_scale": "P5",
    "qmix_paper_scale_mine_floor": "P5",
    "predator_prey_24": "P6",
}
#: the example an experiment runs, where it is not examples/maddpg_pmic.py
EXAMPLE = {
    name: "qmix_pmic" for name in ("qmix_gate", "qmix_predator_prey", "qmix_paper_scale", "qmix_paper_scale_mine_floor")
}


def example_of(experiment: str) -> str:
    """The example app (``examples/<name>.py``) whose runs make up ``experiment``.

    Examples:
        >>> example_of("predator_prey"), example_of("qmix_predator_prey")
        ('maddpg_pmic', 'qmix_pmic')
    """
    return EXAMPLE.get(experiment, "maddpg_pmic")


#: the methods by the names the paper and the results page give them, from a configuration's overrides
#: (as the aggregate groups runs: the overrides that set them apart, ``" "``-joined)
METHODS = {
    "pmic.enabled=False": "MADDPG",
    "pmic.enabled=True": "PMIC-MADDPG",
    "pmic.beta=0": "maximise-only (beta=0)",
    "pmic.alpha=0": "minimise-only (alpha=0)",
    "pmic.dual_buffer=False": "w/o Du-PCB",
    "pmic.alpha=0.1 pmic.beta=0.1 pmic.enabled=True pmic.positive_ties=replace_oldest pmic.weights=reward_scale": (
        "PMIC, no tuning"
    ),
    "pmic.enabled=True pmic.positive_ties=replace_oldest": "PMIC-MADDPG, ties enter D+",
    "pmic.alpha=0.01 pmic.beta=0.1 pmic.enabled=True pmic.mine_bonus_floor=null": "PMIC-MADDPG, alpha 0.01, beta 0.1",
    "pmic.alpha=0.01 pmic.beta=0.1 pmic.enabled=True pmic.mine_bonus_floor=0": (
        "PMIC-MADDPG, alpha 0.01, beta 0.1, MINE floored at 0 in the bonus"
    ),
    "exploration.annealing_frames=500000 exploration.noise=gaussian pmic.enabled=False": (
        "MADDPG, Gaussian noise 0.5 -> 0.05 over 500k frames"
    ),
}


def method_name(configuration: str, experiment: str | None = None) -> str:
    """The method a configuration's overrides make (:data:`METHODS`), else the overrides themselves.

    Args:
        configuration (str): a configuration as the aggregate names it (its distinguishing overrides).
        experiment (str, optional): the experiment of the runs: on one of the QMIX example's
            (:func:`example_of`), MADDPG in the method's name is QMIX.

    Examples:
        >>> method_name("pmic.enabled=True"), method_name("pmic.beta=0.01")
        ('PMIC-MADDPG', 'pmic.beta=0.01')
        >>> method_name("pmic.enabled=True", "qmix_predator_prey"), method_name("pmic.enabled=False", "qmix_gate")
        ('PMIC-QMIX', 'QMIX')
    """
    name = METHODS.get(configuration, configuration)
    if experiment is not None and example_of(experiment) == "qmix_pmic":
        return name.replace("MADDPG", "QMIX")
    return name
