"""The release: what the wheel holds, what a base install (torch, torchrl, tensordict) can do, and the
package's modules importing without a circle.

Run as a script, this file is the base install's check (:func:`base_install_check`): ``.ci/run`` runs it
as ``python -I tests/test_packaging.py`` in a venv that holds only the wheel and its dependencies, so it
imports nothing at the top but the standard library (no pytest).
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import importlib.util
import re
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "torchrl_pmic"
#: the version, where it is stated (pyproject.toml's [project] table)
VERSION = re.search(r'^version = "([^"]+)"$', (ROOT / "pyproject.toml").read_text(), re.M).group(1)

#: the modules the extras a user installs provide, by package (the test, lint, docs and release extras
#: are the developer's); omegaconf comes with hydra-core, and the runner imports it
EXTRA_MODULES = {
    "vmas": "vmas",
    "pettingzoo": "pettingzoo",
    "mpe2": "mpe2",
    "mujoco": "mujoco",
    "gymnasium": "gymnasium",
    "gymnasium-robotics": "gymnasium_robotics",
    "hydra-core": "hydra",
    "tqdm": "tqdm",
    "matplotlib": "matplotlib",
    "wandb": "wandb",
    "tensorboard": "tensorboard",
    "hydra-submitit-launcher": "hydra_plugins",
    "rliable": "rliable",
    "pandas": "pandas",
    "scipy": "scipy",
}
BLOCKED = (*EXTRA_MODULES.values(), "omegaconf", "submitit")
USER_EXTRAS = ("vmas", "pettingzoo", "mpe", "mujoco", "envs", "examples", "wandb", "tensorboard", "sweeps")

#: each registered environment, the library it names and the extra that installs it (smacv2 is no extra's:
#: StarCraft II does not install from PyPI)
ENV_EXTRAS = {
    "vmas_simple_spread": ("VMAS", "vmas"),
    "cooperative_navigation": ("VMAS", "vmas"),
    "predator_prey": ("VMAS", "vmas"),
    "wildlife_rescue": ("VMAS", "vmas"),
    "mpe2_simple_spread": ("PettingZoo's MPE (mpe2)", "mpe"),
    "halfcheetah_2x3": ("MA-MuJoCo (Gymnasium-Robotics)", "mujoco"),
    "halfcheetah_6x1": ("MA-MuJoCo (Gymnasium-Robotics)", "mujoco"),
}


def _raises(call, error: type[BaseException]) -> BaseException:
    try:
        call()
    except error as raised:
        return raised
    raise AssertionError(f"{call} raised no {error.__name__}")


def base_install_check() -> None:
    """What a user with the base install alone gets: the plugin imports and works on random data, and
    building an environment or starting the runner raises an ``ImportError`` naming the extra to install."""
    import torch
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage

    for module in ("vmas", "mpe2", "gymnasium_robotics", "hydra"):
        assert importlib.util.find_spec(module) is None, f"{module} is importable: this is no base install"

    import torchrl_pmic
    from torchrl_pmic import CLUB, MINE, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
    from torchrl_pmic.envs import ENVS, make_env

    assert torchrl_pmic.__version__ == importlib.metadata.version("torchrl-pmic")

    # the plugin on random data: four envs, 25 steps, 5-step episodes, two agents
    torch.manual_seed(0)
    obs, act = ("agents", "observation"), ("agents", "action")
    mine, club = MINE(2 * 4, 2 * 2), CLUB(2 * 4, 2 * 2)
    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(1000), batch_size=32, positive_capacity=50, negative_capacity=50
    )
    rb.append_transform(PMICRewardTransform(mine, club, warmup=10, state_key=obs, action_key=act))
    envs, steps = 4, 25
    done = torch.zeros(envs, steps, 1, dtype=torch.bool)
    done[:, 4::5] = True
    batch = TensorDict(
        {
            "agents": {"observation": torch.randn(envs, steps, 2, 4), "action": torch.rand(envs, steps, 2, 2)},
            "next": {"done": done, "agents": {"reward": torch.randn(envs, steps, 2, 1)}},
        },
        [envs, steps],
    )
    rb.extend(batch)
    assert len(rb) == envs * steps and rb.routing_stats()["episodes_routed"] == envs * steps // 5
    assert len(rb.positive) >= 10 and len(rb.negative) >= 2, (len(rb.positive), len(rb.negative))
    mi_loss = DualMILoss(mine, club)
    mi_loss.set_keys(state=obs, action=act)
    losses = mi_loss.on_replay(rb.positive, rb.negative)
    (losses["loss_mine"] + losses["loss_club"]).backward()
    assert all(param.grad is not None for param in mi_loss.parameters())
    sample = rb.sample()
    assert sample["next", "pmic_reward"].shape == (32, 1) and sample["next", "pmic_reward"].isfinite().all()
    assert sample["next", "pmic_reward"].abs().sum() > 0  # D+ holds its warm-up: the bonus is on

    # every registered environment names its extra (smacv2 says what it needs in its own words)
    assert set(ENVS) - {"smacv2"} == set(ENV_EXTRAS)
    for name, (library, extra) in ENV_EXTRAS.items():
        raised = _raises(lambda name=name: make_env(name), ImportError)
        assert str(raised) == f'{name} needs {library}: pip install "torchrl-pmic[{extra}]"', str(raised)
    # the runner names Hydra's
    import torchrl_pmic.experiments  # the runner's package holds nothing that needs it

    for module, needs in (("config", "Hydra"), ("run", "Hydra and tqdm")):
        raised = _raises(
            lambda module=module: importlib.import_module(f"torchrl_pmic.experiments.{module}"), ImportError
        )
        expected = f'torchrl_pmic.experiments.{module} needs {needs}: pip install "torchrl-pmic[examples]"'
        assert str(raised) == expected, str(raised)
    print(
        f"base install: torchrl_pmic {torchrl_pmic.__version__} imports, its buffer, transform and losses ran, "
        f"and {len(ENV_EXTRAS)} environments and the runner name the extra to install"
    )


# ---------------------------------------------------------------- the tests (pytest)
def _python(code: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_with_the_base_dependencies_only_the_plugin_works_and_the_rest_names_its_extra():
    """The base install's check, here with every extra's modules blocked (``sys.modules[name] = None``)."""
    code = (
        f"import sys, runpy\nfor name in {BLOCKED!r}:\n    sys.modules[name] = None\n"
        f"runpy.run_path({str(Path(__file__))!r}, run_name='__main__')"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr[-4000:]
    assert done.stdout.strip().splitlines()[-1].startswith("base install: torchrl_pmic "), done.stdout


def test_the_blocked_modules_are_those_of_the_users_extras():
    from packaging.requirements import Requirement

    packages = set()
    for line in importlib.metadata.requires("torchrl-pmic") or []:
        requirement = Requirement(line)
        if requirement.marker is not None and any(
            requirement.marker.evaluate({"extra": extra}) for extra in USER_EXTRAS
        ):
            packages.add(requirement.name)
    assert packages - {"torchrl-pmic"} == set(EXTRA_MODULES)


def test_the_wheel_ships_the_package_and_nothing_else(tmp_path):
    """The sdist and the wheel built from it, as ``python -m build`` makes them for a release."""
    done = subprocess.run(
        [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    (wheel,) = tmp_path.glob("torchrl_pmic-*.whl")
    (sdist,) = tmp_path.glob("torchrl_pmic-*.tar.gz")
    assert (wheel.name, sdist.name) == (f"torchrl_pmic-{VERSION}-py3-none-any.whl", f"torchrl_pmic-{VERSION}.tar.gz")
    names = zipfile.ZipFile(wheel).namelist()
    info = f"torchrl_pmic-{VERSION}.dist-info/"
    package = sorted(
        str(path.relative_to(ROOT))
        for path in PACKAGE.rglob("*")
        if path.is_file() and "__pycache__" not in path.parts and path.suffix in (".py", ".typed")
    )
    assert "torchrl_pmic/envs/__init__.py" in package and "torchrl_pmic/experiments/run.py" in package
    assert sorted(name for name in names if not name.startswith(info)) == package
    assert sorted(name for name in names if name.startswith(info)) == sorted(
        info + name for name in ("METADATA", "WHEEL", "RECORD", "top_level.txt", "licenses/LICENSE")
    )
    outside = ("benchmarks/", "tests/", "docs/", "conf/", "examples/")
    assert not [name for name in names if name.startswith(outside) or name.endswith((".csv", ".json", ".yaml"))]
    from packaging.requirements import Requirement

    metadata = zipfile.ZipFile(wheel).read(info + "METADATA").decode().splitlines()
    assert f"Version: {VERSION}" in metadata
    requirements = [Requirement(line.split(": ", 1)[1]) for line in metadata if line.startswith("Requires-Dist: ")]
    base = sorted(requirement.name for requirement in requirements if requirement.marker is None)
    assert base == ["numpy", "tensordict", "torch", "torchrl"], base  # the rest, extras'


def test_the_version_is_pyprojects_as_installed():
    import torchrl_pmic

    assert torchrl_pmic.__version__ == VERSION, "an install older than pyproject.toml: pip install -e ."


# ---------------------------------------------------------------- no import circle
def _package_imports() -> dict[str, set[str]]:
    """Each module of the package and the package's modules it imports (at the top or in a function)."""
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        imported = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name for alias in node.names if alias.name in modules}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in modules:
                for alias in node.names:  # `from pkg import module` imports the module
                    inner = f"{node.module}.{alias.name}"
                    imported.add(inner if inner in modules else node.module)
        graph[name] = imported - {name}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    circles = []

    def visit(start: str, node: str, path: list[str]) -> None:
        for nxt in sorted(graph[node]):
            if nxt == start:
                circles.append([*path, start])
            elif nxt > start and nxt not in path:  # each circle once, from its smallest module
                visit(start, nxt, [*path, nxt])

    for start in sorted(graph):
        visit(start, start, [start])
    return circles


def test_no_module_of_the_package_imports_one_that_imports_it_back():
    graph = _package_imports()
    assert {"torchrl_pmic.experiments.config", "torchrl_pmic.experiments.run"} <= set(graph)
    assert _circles(graph) == []
    # the former circle, to show that one is found: config importing run, which imports config
    graph["torchrl_pmic.experiments.config"].add("torchrl_pmic.experiments.run")
    assert ["torchrl_pmic.experiments.config", "torchrl_pmic.experiments.run", "torchrl_pmic.experiments.config"] in (
        _circles(graph)
    )


def test_the_runners_config_works_without_its_run_module():
    """config.py without run.py: Hydra's refusals and the Ctrl-C line (what once imported run.py from there)."""
    code = (
        "import sys\nsys.modules['torchrl_pmic.experiments.run'] = None\n"
        "from torchrl_pmic.experiments.config import hydra_errors_as_one_line\n"
        "try:\n    with hydra_errors_as_one_line():\n        raise KeyboardInterrupt\n"
        "except SystemExit as stop:\n    print(stop.code)\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "130"
    assert "stopped by Ctrl-C before training began" in done.stderr


if __name__ == "__main__":
    base_install_check()
