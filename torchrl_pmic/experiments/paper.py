"""The paper's experiments as override sets of examples/maddpg_pmic.py (what ``benchmarks/reproduce.py`` runs).

Each experiment is ``(fixed overrides, {group: overrides swept or set}, default frames per
run, title)``: ``benchmarks/reproduce.py EXPERIMENT`` runs one Hydra sweep per group over
the seeds, with the fixed overrides on every run. :data:`REUSE` names the experiments whose
runs another experiment's aggregate includes (the full method and MADDPG, run once).
"""

from __future__ import annotations

__all__ = ["EXPERIMENTS", "REUSE"]

#: experiment -> (fixed overrides, {group: overrides swept or set}, default frames, title)
EXPERIMENTS = {
    "wildlife_rescue": (
        ["env=wildlife_rescue"],
        {"maddpg_and_pmic": ["pmic.enabled=true,false"], "maximise_only": ["pmic.beta=0"]},
        192_000,
        "Wildlife Rescue: MADDPG, PMIC-MADDPG, maximise-only (beta=0)",
    ),
    "cooperative_navigation": (
        ["env=cooperative_navigation"],
        {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
        480_000,
        "Cooperative Navigation (paper's reward): MADDPG vs PMIC-MADDPG",
    ),
    "predator_prey": (
        ["env=predator_prey"],
        {"maddpg_and_pmic": ["pmic.enabled=true,false"]},
        480_000,
        "Predator-Prey, 3 predators: MADDPG vs PMIC-MADDPG",
    ),
    "exploration": (
        ["env=predator_prey", "pmic.enabled=false"],
        {"maddpg_gaussian": ["exploration.noise=gaussian", "exploration.annealing_frames=500000"]},
        480_000,
        "Predator-Prey, 3 predators, MADDPG: OU noise (the authors', default) vs Gaussian 0.5 -> 0.05",
    ),
    "ablations": (
        ["env=cooperative_navigation"],
        {
            "without_du_pcb": ["pmic.dual_buffer=false"],
            "minimise_only": ["pmic.alpha=0"],
            "maximise_only": ["pmic.beta=0"],
        },
        480_000,
        "Ablations on Cooperative Navigation: w/o Du-PCB, minimise-only, maximise-only, full",
    ),
}
#: experiments whose runs an experiment's aggregate includes (the full method and MADDPG, run once)
REUSE = {"ablations": ["cooperative_navigation"], "exploration": ["predator_prey"]}
