"""The committed runs' saved configs read on today's schema (``reproduction.run_configs``): every spelling
the committed records hold, and each former option read as what it meant."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from reproduction.run_configs import load_committed_run_config
from torchrl_pmic.experiments.config import (
    MADDPGExperimentConfig,
    QMIXExperimentConfig,
    check_config,
    load_run_config,
)

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "benchmarks" / "results"


def _save(run_dir: Path, saved: dict) -> Path:
    (run_dir / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create(saved), run_dir / ".hydra" / "config.yaml")
    return run_dir


#: PyYAML's C loader where it is built with it (ten times faster over the committed configs)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _read(path: Path) -> dict:
    return yaml.load(path.read_text(), Loader=_LOADER)


def _flat(value, path: str = "") -> dict[str, object]:
    if isinstance(value, dict) and path != "env.kwargs.":
        return {name: leaf for key, item in value.items() for name, leaf in _flat(item, f"{path}{key}.").items()}
    return {path.rstrip("."): value}


def _spellings() -> dict[tuple, Path]:
    """One committed run for each way the committed configs spell their options: the options they hold and
    the values of those that were merged since (``fused``, ``row_sums``, ``scale_free``)."""
    found: dict[tuple, Path] = {}
    for path in sorted(RESULTS.glob("*/runs/**/.hydra/config.yaml")):
        flat = _flat(_read(path))
        former = tuple(flat.get(name) for name in ("pmic.mine.fused", "pmic.mine.row_sums", "pmic.scale_free"))
        found.setdefault((frozenset(flat), former), path.parent.parent)
    return found


def test_every_spelling_of_the_committed_runs_reads_on_todays_schema_with_its_values():
    spellings = _spellings()
    assert len(spellings) >= 7  # the renames, embed_dim, fused/row_sums, scale_free, QMIX's own config
    current = 0
    for run in spellings.values():
        saved = _flat(_read(run / ".hydra" / "config.yaml"))
        schema = QMIXExperimentConfig if any(name.startswith("qmix.") for name in saved) else MADDPGExperimentConfig
        cfg = load_committed_run_config(run, schema)
        check_config(cfg)
        now = _flat(OmegaConf.to_container(cfg))
        # every option still spelled as the run spelled it keeps the run's value
        kept = {name: value for name, value in saved.items() if name in now}
        assert {name: now[name] for name in kept} == kept, run
        warmup = saved.get("pmic.warmup") if saved.get("pmic.warmup") is not None else saved["pmic.warmup_transitions"]
        assert now["pmic.warmup_transitions"] == warmup, run
        if set(saved) <= set(now):  # made with today's spelling: the package reads it the same
            current += 1
            assert load_run_config(run, schema) == cfg, run
    assert current >= 2  # MADDPG's and QMIX's


def test_a_qmix_run_made_when_the_examples_shared_maddpgs_schema_before_the_renames(tmp_path):
    saved = OmegaConf.to_container(OmegaConf.structured(MADDPGExperimentConfig))
    pmic = saved["pmic"]
    pmic["warmup"], pmic["interval"] = pmic.pop("warmup_transitions") + 7, pmic.pop("estimator_interval") + 2
    del pmic["mine"]["embed_dim"]
    pmic["mine"]["hidden"] = 100
    saved["qmix"] = {"mixer": "vdn"}
    run = _save(tmp_path, saved)
    with pytest.raises(ValueError, match=r"config\.yaml: pmic\.warmup is not an option of QMIXExperimentConfig"):
        load_run_config(run, QMIXExperimentConfig)  # the package reads today's spelling only
    cfg = load_committed_run_config(run, QMIXExperimentConfig)
    assert (cfg.pmic.warmup_transitions, cfg.pmic.estimator_interval, cfg.pmic.mine.embed_dim) == (507, 3, 100)
    assert cfg.qmix.mixer == "vdn" and "exploration" not in cfg and "actor_lr" not in cfg.train
    check_config(cfg)


@pytest.mark.parametrize(
    "former, implementation",
    [
        ({}, "fused_softplus"),  # a config without either: read with their defaults, true and softplus
        ({"fused": True, "row_sums": "softplus"}, "fused_softplus"),
        ({"fused": True, "row_sums": "sigmoid_products"}, "fused"),
        ({"fused": False, "row_sums": "sigmoid_products"}, "tensor"),
    ],
)
def test_runs_made_with_fused_and_row_sums_read_as_the_implementation_those_gave(tmp_path, former, implementation):
    saved = OmegaConf.to_container(OmegaConf.structured(MADDPGExperimentConfig))
    del saved["pmic"]["mine"]["implementation"]
    saved["pmic"]["mine"].update(former)
    cfg = load_committed_run_config(_save(tmp_path, saved))
    assert cfg.pmic.mine.implementation == implementation
    assert "fused" not in cfg.pmic.mine and "row_sums" not in cfg.pmic.mine
    check_config(cfg)


@pytest.mark.parametrize("scale_free, weights", [(None, "nats"), (False, "nats"), (True, "reward_units")])
def test_runs_made_with_scale_free_read_as_the_weights_it_meant(tmp_path, scale_free, weights):
    saved = OmegaConf.to_container(OmegaConf.structured(MADDPGExperimentConfig))
    del saved["pmic"]["weights"], saved["pmic"]["estimate_floor"], saved["pmic"]["positive_ties"]
    if scale_free is not None:
        saved["pmic"]["scale_free"] = scale_free
    cfg = load_committed_run_config(_save(tmp_path, saved))
    assert cfg.pmic.weights == weights and "scale_free" not in cfg.pmic
    assert (cfg.pmic.estimate_floor, cfg.pmic.positive_ties) == (0.1, "keep_oldest")  # options added since
    check_config(cfg)


def test_a_run_config_that_is_not_a_mapping_is_refused_with_its_path(tmp_path):
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text("- seed\n- 3\n")
    with pytest.raises(ValueError, match=r"config\.yaml: expected a mapping of options, got a ListConfig"):
        load_committed_run_config(tmp_path)
