"""Every recorded command composes the same config as before the configs were regrouped by role.

``tests/data/config_snapshot.json`` holds, for each example and each override set below, the
config Hydra composed (every value, interpolations resolved) at commit d5bf9d2, the last
commit before ``conf/`` was regrouped (task files, the ``tuned`` group); an override set the
example refused is recorded as refused. It was made on a checkout of d5bf9d2 with this file
copied in:

    python tests/test_config_snapshot.py tests/data/config_snapshot.json

The override sets are every environment config there was (``env=<name>`` alone) and the
commands recorded in docs/*.md, in ``benchmarks/results/*/experiment.json`` and in the
paper's experiment table (``benchmarks/reproduce.py``), sweeps spelled out one value each.
The differences allowed are :data:`REMOVED`, null fields the schema kept for renamed
options, which it no longer has, MINE's ``fused`` and ``row_sums``, now the one
``pmic.mine.implementation`` (:func:`merged_mine_options`), and ``pmic.scale_free``, now
``pmic.weights``, beside the PMIC options added since at their defaults
(:func:`added_pmic_options`); a recorded command that sets one of those is composed in
today's spelling (:data:`RESPELLED`).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SNAPSHOT = ROOT / "tests" / "data" / "config_snapshot.json"
EXAMPLES = ("maddpg_pmic", "qmix_pmic", "masac_pmic")

#: options the schema had at d5bf9d2 and no longer has (always null there: a renamed option's former name)
REMOVED = {"pmic.warmup", "pmic.interval"}

#: options added since d5bf9d2, and the value every recorded command composes for them (their defaults:
#: each is off, or a report only, so that the commands run the same experiments)
ADDED = {
    "pmic.warmup_report_frames": 100_000,
    "pmic.positive_ties": "keep_oldest",
    "pmic.estimate_floor": 0.1,
    "pmic.compile": False,
    "pmic.mine_bonus_floor": None,
}

#: defaults changed since d5bf9d2 that change nothing a run computes, ``option: (then, now)``: a recorded
#: command that composed the former default composes the new one
CHANGED_DEFAULTS = {"checkpoint.keep": (2, 1)}  # one checkpoint on disk by default (a default run's 525 MB was two)

#: recorded overrides of options since merged, and how they are spelled today
RESPELLED = {"pmic.mine.row_sums=softplus": "pmic.mine.implementation=fused_softplus"}

#: the environment configs of d5bf9d2 (conf/env/*.yaml)
ENVS = (
    "cooperative_navigation",
    "halfcheetah_2x3",
    "halfcheetah_6x1",
    "mpe2_simple_spread",
    "predator_prey",
    "predator_prey_12",
    "predator_prey_24",
    "predator_prey_6",
    "smacv2",
    "vmas_simple_spread",
    "wildlife_rescue",
)
#: what benchmarks/reproduce.py adds to a campaign's runs
CAMPAIGN = [
    "total_frames=4000000",
    "eval.interval_frames=400000",
    "checkpoint.interval_frames=0",
    "progress=false",
    "resume=auto",
]
SHORT = ["total_frames=480000", "eval.interval_frames=48000", "checkpoint.interval_frames=0", "progress=false"]
RECORDED: list[list[str]] = [
    [],
    *([f"env={env}"] for env in ENVS),
    # the paper's experiment table (benchmarks/reproduce.py): fixed overrides + a group's
    *([f"env={env}", f"pmic.enabled={on}"] for env in ENVS if env != "smacv2" for on in ("true", "false")),
    ["env=wildlife_rescue", "pmic.beta=0"],
    ["env=predator_prey", "pmic.enabled=false", "exploration.noise=gaussian", "exploration.annealing_frames=500000"],
    ["env=predator_prey", "pmic.dual_buffer=false"],
    ["env=predator_prey", "pmic.alpha=0"],
    ["env=predator_prey", "pmic.beta=0"],
    ["env=predator_prey", "pmic.enabled=true", *CAMPAIGN],
    ["env=wildlife_rescue", "pmic.enabled=false", *CAMPAIGN],
    ["env=halfcheetah_6x1", "pmic.enabled=true", *CAMPAIGN],
    # benchmarks/results/*/experiment.json
    ["env=predator_prey", "pmic.enabled=true", "env.num_envs=32", *SHORT],
    ["env=predator_prey", "pmic.enabled=true", "env.num_envs=128", "collector.frames_per_batch=3200", *SHORT],
    ["env=predator_prey", "pmic.enabled=true", "env.num_envs=256", "collector.frames_per_batch=6400", *SHORT],
    ["seed=3", "env=predator_prey", "pmic.beta=0.01", *SHORT],
    ["env=predator_prey", "pmic.enabled=true", "model.activation=tanh", *SHORT],
    [
        "env=predator_prey",
        "pmic.enabled=true",
        "model.activation=tanh",
        *SHORT,
        "pmic.mine.row_sums=softplus",
        "model.fast_tanh=false",
    ],
    # docs/*.md
    ["env=wildlife_rescue", "pmic.enabled=false", "seed=2", "total_frames=300000"],
    ["env=wildlife_rescue", "pmic.enabled=true", "pmic.beta=0.01", "total_frames=200000", "eval.interval_frames=50000"],
    ["env=wildlife_rescue", "pmic.enabled=true", "pmic.beta=0.001", "checkpoint.enabled=false", "progress=false"],
    ["env=wildlife_rescue", "+env.kwargs.hold_steps=4", "+env.kwargs.tiger_position=[0,0.6]"],
    ["seed=4", "pmic.enabled=false"],
    ["logger=wandb"],
    ["logger=tensorboard"],
    ["logger=none"],
    ["pmic.alpha=0"],
    ["pmic.alpha=0.001", "train.gamma=0.99"],
    ["pmic.beta=0"],
    ["pmic.dual_buffer=false"],
    ["pmic.mine.bound=dv", "pmic.estimator_interval=2", "pmic.positive_capacity=2000"],
    ["total_frames=64000"],
    ["masac.num_qvalue_nets=1", "env=wildlife_rescue"],
    ["qmix.mixer=vdn"],
    *(["env=smacv2", f"env.map={name}"] for name in ("3s5z", "MMM2", "MMM", "2s3z", "3s_vs_5z", "10m_vs_11m")),
    ["env=predator_prey", "env.n_agents=12"],
]


def config_name(example: str) -> str:
    """The primary config ``examples/<example>.py`` names in its ``@hydra.main``."""
    found = re.search(r'config_name="([^"]+)"', (ROOT / "examples" / f"{example}.py").read_text())
    assert found, f"examples/{example}.py: no config_name in its @hydra.main"
    return found.group(1)


def compose_all() -> dict[str, dict[str, object]]:
    """``{example: {" ".join(overrides): every value, or "refused: <error type>"}}`` from this checkout's conf/."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchrl_pmic.experiments.config import register_configs

    register_configs()
    composed: dict[str, dict[str, object]] = {}
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for example in EXAMPLES:
            composed[example] = {}
            for overrides in RECORDED:
                try:
                    today = [RESPELLED.get(override, override) for override in overrides]
                    cfg = compose(config_name(example), overrides=today)
                    value: object = OmegaConf.to_container(cfg, resolve=True)
                except Exception as err:  # noqa: BLE001 - what the example refused is part of the record
                    value = f"refused: {type(err).__name__}"
                composed[example][" ".join(overrides)] = value
    return composed


def dump(composed: dict[str, dict[str, object]]) -> str:
    """The snapshot's text: one line per example and command, keys sorted."""
    lines = []
    for example, runs in sorted(composed.items()):
        entries = [f"  {json.dumps(command)}: {json.dumps(runs[command], sort_keys=True)}" for command in sorted(runs)]
        lines.append(f" {json.dumps(example)}: {{\n" + ",\n".join(entries) + "\n }")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def _flat(value, path: str = "") -> dict[str, object]:
    if isinstance(value, dict):
        return {name: leaf for key, item in value.items() for name, leaf in _flat(item, f"{path}{key}.").items()}
    return {path.rstrip("."): value}


def merged_mine_options(flat: dict[str, object]) -> dict[str, object]:
    """A flat config of d5bf9d2 with ``pmic.mine.fused`` and ``pmic.mine.row_sums`` as the
    ``pmic.mine.implementation`` they select (``MINE(implementation=...)``)."""
    flat = dict(flat)
    fused, row_sums = flat.pop("pmic.mine.fused", None), flat.pop("pmic.mine.row_sums", None)
    if fused is not None:
        flat["pmic.mine.implementation"] = {"softplus": "fused_softplus", "sigmoid_products": "fused"}[row_sums]
        if not fused:
            flat["pmic.mine.implementation"] = "tensor"
    return flat


def added_pmic_options(flat: dict[str, object]) -> dict[str, object]:
    """A flat config of d5bf9d2 with ``pmic.scale_free`` as the ``pmic.weights`` it meant
    (``true``: ``reward_units``) and the options added since (:data:`ADDED`) at their defaults."""
    flat = dict(flat)
    if "pmic.scale_free" in flat:
        flat["pmic.weights"] = "reward_units" if flat.pop("pmic.scale_free") else "nats"
        flat.update(ADDED)
    return flat


def test_every_recorded_command_composes_the_values_it_composed_before():
    pytest.importorskip("hydra")
    snapshot = json.loads(SNAPSHOT.read_text())
    now = compose_all()
    assert set(now) == set(snapshot)
    for example, runs in snapshot.items():
        assert set(now[example]) == set(runs), example
        for command, before in runs.items():
            after = now[example][command]
            if isinstance(before, str) or isinstance(after, str):
                assert after == before, f"{example} {command!r}"
                continue
            expected = {
                name: leaf
                for name, leaf in added_pmic_options(merged_mine_options(_flat(before))).items()
                if name not in REMOVED
            }
            for name, (then, today) in CHANGED_DEFAULTS.items():
                if expected.get(name) == then:
                    expected[name] = today
            assert _flat(after) == expected, f"{example} {command!r}"


def test_the_snapshot_covers_every_example_and_refusal_it_should():
    snapshot = json.loads(SNAPSHOT.read_text())
    assert set(snapshot) == set(EXAMPLES)
    # every environment composed for every example; MADDPG's exploration refused by the others
    for example in EXAMPLES:
        for env in ENVS:
            assert isinstance(snapshot[example][f"env={env}"], dict), (example, env)
    gaussian = "env=predator_prey pmic.enabled=false exploration.noise=gaussian exploration.annealing_frames=500000"
    assert isinstance(snapshot["maddpg_pmic"][gaussian], dict)
    assert snapshot["qmix_pmic"][gaussian].startswith("refused")
    assert snapshot["maddpg_pmic"]["env=wildlife_rescue"]["train"]["actor_lr"] == 0.001
    assert snapshot["maddpg_pmic"]["env=predator_prey_12"]["pmic"]["alpha"] == 0.1


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else SNAPSHOT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dump(compose_all()))
    print(f"wrote {out}")
