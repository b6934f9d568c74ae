"""conf/ by role: task files hold the task, conf/tuned/ what is tuned for it, and no tuned file is lost.

``env=<task>`` loads ``conf/tuned/<task>.yaml`` and ``conf/tuned/<algorithm>/<task>.yaml`` as
*optional* entries: a file misnamed there would never load, silently. These checks read the
YAML files only (what they compose to: tests/test_config_snapshot.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

CONF = Path(__file__).resolve().parents[1] / "conf"
TASKS = sorted(path.stem for path in (CONF / "env").glob("*.yaml"))
#: the examples' own subgroups of conf/tuned/, by the primary config that loads each
ALGORITHMS = {"maddpg": "maddpg_pmic.yaml", "qmix": "qmix_pmic.yaml", "masac": "masac_pmic.yaml"}


def load(path: Path) -> dict:
    content = yaml.safe_load(path.read_text()) or {}
    assert isinstance(content, dict), f"{path}: expected a mapping"
    return content


def included(path: Path) -> list[str]:
    """The configs of the same group that ``path``'s defaults list loads (``- predator_prey``)."""
    return [entry for entry in load(path).get("defaults", []) if isinstance(entry, str) and entry != "_self_"]


@pytest.mark.parametrize("task", TASKS)
def test_a_task_file_holds_the_task_only(task):
    path = CONF / "env" / f"{task}.yaml"
    assert path.read_text().startswith("# @package _global_\n"), path
    content = load(path)
    assert set(content) <= {"defaults", "env", "collector"}, f"{path}: {sorted(content)}"
    assert set(content.get("collector", {})) <= {"frames_per_batch"}, path
    for base in included(path):
        assert (CONF / "env" / f"{base}.yaml").exists(), f"{path}: no conf/env/{base}.yaml"


def test_every_tuned_file_is_a_tasks_or_loaded_by_one():
    for folder in [CONF / "tuned", *(CONF / "tuned" / name for name in ALGORITHMS)]:
        files = {path.stem: path for path in folder.glob("*.yaml")}
        bases = {base for path in files.values() for base in included(path)}
        for name, path in files.items():
            assert name in TASKS or name in bases, f"{path}: no conf/env/{name}.yaml, and no tuned file loads it"
            assert "env" not in load(path), f"{path}: the task's own options belong in conf/env/{name}.yaml"
        assert bases <= set(files), f"{folder}: loads {sorted(bases - set(files))}, which it lacks"


def test_the_tuned_subgroups_are_the_examples_and_each_example_loads_its_own():
    subgroups = {path.name for path in (CONF / "tuned").iterdir() if path.is_dir()}
    assert subgroups <= set(ALGORITHMS), sorted(subgroups)
    for algorithm, primary in ALGORITHMS.items():
        defaults = load(CONF / primary)["defaults"]
        assert {"optional tuned": "${env}"} in defaults, primary
        assert {f"optional tuned/{algorithm}": "${env}"} in defaults, primary
        others = [f"optional tuned/{other}" for other in ALGORITHMS if other != algorithm]
        assert not any(key in entry for entry in defaults if isinstance(entry, dict) for key in others), primary
