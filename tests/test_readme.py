"""The README as a new user reads it: its first lines set up, test and run; its "compose it in your own pipeline"
example is a PMIC-MADDPG update that runs as written; the extras it names are pyproject's, sized to what they
enable; and its key results are RESULTS.md's."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

README = Path(__file__).resolve().parents[1] / "README.md"
ROOT = README.parent
RESULTS = ROOT / "docs" / "RESULTS.md"


def test_readme_starts_with_clone_install_test_and_main_command():
    first_block = re.search(r"```bash\n(.*?)```", README.read_text(), re.S).group(1).splitlines()
    assert re.match(r"git clone \S+ torchrl-pmic && cd torchrl-pmic$", first_block[0])
    assert first_block[1].startswith("pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu && ")
    assert 'pip install -e ".[test]"' in first_block[1]  # what the test command on the next line needs
    assert first_block[2].startswith("python -m pytest ")
    assert first_block[3].startswith("python examples/maddpg_pmic.py ")


def pipeline_snippet() -> str:
    return re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)


def run_snippet(code: str) -> dict:
    """Runs README code in a namespace of its own, on one torch thread (seconds, not a minute, on a loaded machine)."""
    namespace: dict = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        exec(compile(code, str(README), "exec"), namespace)
    finally:
        torch.set_num_threads(threads)
    return namespace


def test_readme_pipeline_example_is_a_pmic_maddpg_update_that_runs():
    pytest.importorskip("vmas")
    namespace = run_snippet(pipeline_snippet())
    rb, batch, loss = namespace["rb"], namespace["batch"], namespace["loss"]
    assert len(rb) == 32 * 25 * 10
    assert len(rb.positive) > 0 and len(rb.negative) > 0
    assert (
        type(namespace["maddpg"]).__name__ == "DDPGLoss" and type(namespace["target_update"]).__name__ == "SoftUpdate"
    )
    assert torch.isfinite(loss["loss_value"]) and torch.isfinite(loss["loss_actor"])  # the critic reads group dones
    # D+ warmed up (500 transitions): the bonus is on in the batch the critic learned from
    assert len(rb.positive) >= 500 and rb.transform[0].active
    assert (batch["next", "pmic_reward"] != 0).all()
    assert all(torch.isfinite(value) for value in namespace["mi"].values())


def test_readme_pipeline_example_survives_a_batch_with_no_finished_episode():
    pytest.importorskip("vmas")
    code = pipeline_snippet()
    for long, short in (
        ("frames_per_batch=32 * 25", "frames_per_batch=32 * 10"),
        ("total_frames=32 * 25 * 10", "total_frames=32 * 10"),
    ):
        assert long in code
        code = code.replace(long, short)  # one batch of 10 steps: no 25-step episode ends in it
    namespace = run_snippet(code)
    rb, mi = namespace["rb"], namespace["mi"]
    assert len(rb) == 32 * 10 and len(rb.positive) == 0 and len(rb.negative) == 0
    assert math.isnan(mi["mi_mine"]) and math.isnan(mi["mi_club"])  # both sides skipped, no RuntimeError
    assert torch.isfinite(namespace["loss"]["loss_value"])  # the MADDPG update ran all the same


def test_readme_discrete_sketch_says_it_is_one_and_names_the_runnable_test():
    section = re.search(r"^### Discrete actions \(QMIX\)\n(.*?)^## ", README.read_text(), re.S | re.M).group(1)
    assert "a sketch, not\nrunnable as it stands" in section
    assert "`tests/test_discrete_pipeline.py`" in section and (ROOT / "tests" / "test_discrete_pipeline.py").exists()


def test_readme_wildlife_rescue_snippet_runs(capsys):
    pytest.importorskip("vmas")
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    snippet = next(block for block in blocks if "behaviour_fractions" in block)
    exec(compile(snippet, str(README), "exec"), {})
    printed = capsys.readouterr().out
    assert "'tiger/tiger'" in printed and "'other'" in printed


def test_readme_key_results_are_those_of_results_page():
    """Every "mean [low, high]" figure in the README's key results stands in docs/RESULTS.md as written:
    when RESULTS.md is regenerated with other figures, the README's table is updated with it."""
    section = re.search(r"^## Key results\n(.*?)^## ", README.read_text(), re.S | re.M).group(1)
    assert "docs/RESULTS.md" in section and "post hoc" in section
    figures = re.findall(r"-?\d+\.\d+ \[-?\d+\.\d+, -?\d+\.\d+\]", section)
    assert len(figures) >= 8  # the table: two methods on four tasks
    results = RESULTS.read_text()
    missing = [figure for figure in figures if figure not in results]
    assert not missing, f"README's key results not in docs/RESULTS.md (update the README from it): {missing}"


# ---------------------------------------------------------------- the extras


def extras() -> dict[str, list]:
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    from packaging.requirements import Requirement

    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    return {name: [Requirement(line) for line in lines] for name, lines in table.items()}


def packages(name: str, table: dict) -> set[str]:
    """The packages extra ``name`` installs, its self-references ("torchrl-pmic[...]") followed."""
    found = set()
    for requirement in table[name]:
        if requirement.name == "torchrl-pmic":
            for extra in requirement.extras:
                found |= packages(extra, table)
        else:
            found.add(requirement.name)
    return found


def test_each_pin_stands_in_one_extra_and_the_unions_name_extras():
    table = extras()
    owners: dict[str, list] = {}
    for name, requirements in table.items():
        for requirement in requirements:
            if requirement.name != "torchrl-pmic":
                owners.setdefault(requirement.name, []).append(name)
    repeated = {package: names for package, names in owners.items() if len(names) > 1}
    assert not repeated, f"packages listed in more than one extra (reference the extra instead): {repeated}"
    assert packages("envs", table) == packages("vmas", table) | packages("mpe", table) | packages("mujoco", table)
    everything = set().union(*(packages(name, table) for name in table))
    assert packages("all", table) == everything
    assert packages("test", table) >= packages("envs", table) | packages("examples", table) | packages("sweeps", table)


def test_extras_are_sized_to_what_they_enable():
    table = extras()
    assert packages("vmas", table) == {"vmas"}
    assert packages("mpe", table) == {"pettingzoo", "mpe2"}
    assert packages("mujoco", table) == {"mujoco", "gymnasium", "gymnasium-robotics", "pettingzoo"}
    assert packages("examples", table) == {"hydra-core", "tqdm", "matplotlib"}  # the default logger is csv
    assert packages("wandb", table) == {"wandb"} and packages("tensorboard", table) == {"tensorboard"}


def test_every_extra_the_readme_and_ci_install_exists():
    table = extras()
    named = re.findall(r"\.\[([\w,-]+)\]", README.read_text() + (ROOT / ".ci" / "run").read_text())
    assert '".[vmas,examples]"' in README.read_text()  # the default run's smallest set
    unknown = {extra for group in named for extra in group.split(",")} - set(table)
    assert not unknown, f"extras named in README.md or .ci/run that pyproject.toml does not define: {unknown}"


#: what the extras other than "vmas" and "examples" install, by import name
NOT_IN_THE_SMALLEST_SET = (
    "pettingzoo",
    "mpe2",
    "mujoco",
    "gymnasium",
    "gymnasium_robotics",
    "wandb",
    "tensorboard",
    "submitit",
    "hydra_plugins.hydra_submitit_launcher",
    "rliable",
    "pandas",
    "scipy",
    "hypothesis",
)


@pytest.mark.slow
def test_default_run_needs_only_the_vmas_and_examples_extras(tmp_path):
    """The default example runs with every package of the other extras made unimportable (a venv of
    ``.[vmas,examples]`` only, as near as one interpreter gets to it)."""
    pytest.importorskip("vmas")
    pytest.importorskip("hydra")
    from example_runs import TINY

    code = (
        "import runpy, sys\n"
        f"for name in {NOT_IN_THE_SMALLEST_SET!r}:\n"
        "    sys.modules[name] = None  # import raises ImportError, find_spec gives None\n"
        f"sys.argv = [{str(ROOT / 'examples' / 'maddpg_pmic.py')!r}, *sys.argv[1:]]\n"
        "runpy.run_path(sys.argv[0], run_name='__main__')\n"
    )
    overrides = [*TINY, "total_frames=400", "checkpoint.enabled=false", f"hydra.run.dir={tmp_path / 'run'}"]
    result = subprocess.run(
        [sys.executable, "-c", code, *overrides],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "summary: frames=400" in result.stdout
