"""The committed runs' saved configs, read on today's schema.

A run keeps the options Hydra composed for it (``<run>/.hydra/config.yaml``) as its code then
spelled them, and the records under ``benchmarks/results/`` are not rewritten: they say what was
run. The installed package reads a run's config as today's code writes it
(:func:`torchrl_pmic.experiments.config.load_run_config`); what the options were called, merged
from or shared before lives here, on the side that reads those runs:

- ``pmic.warmup`` and ``pmic.interval``, now ``pmic.warmup_transitions`` and ``pmic.estimator_interval``
  (:data:`FORMER_PMIC_NAMES`);
- no ``pmic.mine.embed_dim``: MINE's embedding width was ``pmic.mine.hidden``;
- ``pmic.mine.fused`` and ``pmic.mine.row_sums``, now the one ``pmic.mine.implementation`` they selected;
- ``pmic.scale_free``, now ``pmic.weights`` (``true`` was ``reward_units``);
- options the schema no longer has (those the examples shared before each had its own config, such as
  QMIX's ``exploration``): left out.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["FORMER_PMIC_NAMES", "load_committed_run_config", "migrate"]

#: ``pmic`` options that runs made before their renaming have under their former names
FORMER_PMIC_NAMES = {"warmup": "warmup_transitions", "interval": "estimator_interval"}


def load_committed_run_config(run_dir, schema=None):
    """A run's config (``<run_dir>/.hydra/config.yaml``) on today's schema, whatever code made the run.

    Args:
        run_dir (str or Path): the run's directory.
        schema (type, optional): the example's config class
            (:class:`~torchrl_pmic.experiments.config.QMIXExperimentConfig`, ...). Defaults to
            :class:`~torchrl_pmic.experiments.config.MADDPGExperimentConfig`.

    Raises:
        ValueError: the file is not a mapping of options (one line naming it).
    """
    from omegaconf import DictConfig, OmegaConf

    from torchrl_pmic.experiments.config import MADDPGExperimentConfig

    path = Path(run_dir) / ".hydra" / "config.yaml"
    saved = OmegaConf.load(path)
    if not isinstance(saved, DictConfig):
        raise ValueError(f"{path}: expected a mapping of options, got a {type(saved).__name__}")
    migrate(saved)
    base = OmegaConf.structured(schema or MADDPGExperimentConfig)
    return OmegaConf.merge(base, _known_only(saved, base))


def migrate(saved) -> None:
    """Respells, in place, the ``pmic`` options of a run's saved config (a ``DictConfig``) as today's code
    spells them; what the schema no longer has is left for the merge to leave out.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> saved = OmegaConf.create({"pmic": {"warmup": 500, "scale_free": True, "mine": {"hidden": 100}}})
        >>> migrate(saved)
        >>> OmegaConf.to_container(saved)  # doctest: +NORMALIZE_WHITESPACE
        {'pmic': {'mine': {'hidden': 100, 'embed_dim': 100, 'implementation': 'fused_softplus'},
                  'warmup_transitions': 500, 'weights': 'reward_units'}}
    """
    from omegaconf import open_dict

    from torchrl_pmic.experiments.config import MINEConfig

    with open_dict(saved):
        pmic = saved.get("pmic")
        if pmic is None:
            return
        for old, new in FORMER_PMIC_NAMES.items():
            if old in pmic:
                value = pmic.pop(old)
                if value is not None:  # a schema that kept the former name beside the new one held null there
                    pmic[new] = value
        if "mine" in pmic and "embed_dim" not in pmic.mine:
            pmic.mine.embed_dim = pmic.mine.get("hidden", MINEConfig.hidden)
        if "mine" in pmic and "implementation" not in pmic.mine:
            pmic.mine.implementation = _former_mine_implementation(pmic.mine)
        if "weights" not in pmic:  # the former pmic.scale_free=true is weights=reward_units
            pmic.weights = "reward_units" if pmic.pop("scale_free", False) else "nats"


def _former_mine_implementation(mine) -> str:
    """``pmic.mine.implementation`` of a run made with the former ``fused`` and ``row_sums`` options, their
    defaults then being ``true`` and ``softplus``."""
    if not mine.pop("fused", True):
        mine.pop("row_sums", None)
        return "tensor"
    return {"softplus": "fused_softplus", "sigmoid_products": "fused"}[mine.pop("row_sums", "softplus")]


def _known_only(saved, base):
    """``saved`` without the keys ``base`` lacks (options a former, shared schema had), recursively."""
    from omegaconf import DictConfig, OmegaConf

    kept = {}
    for key, value in saved.items():
        if key not in base:
            continue
        kept[key] = (
            _known_only(value, base[key])
            if isinstance(value, DictConfig) and isinstance(base[key], DictConfig)
            else value
        )
    return OmegaConf.create(kept)
