"""The repository's shape: the plugin stands alone, the runner wing is separate, the reproduction side
(``benchmarks/``) stays out of the package, no import cycles."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "torchrl_pmic"
WING = "torchrl_pmic.experiments"
#: the reproduction side's shared modules, imported by its scripts as ``reproduction``
SHARED = ROOT / "benchmarks" / "reproduction"
#: what only the runner wing (and the env factories, lazily) may load
OPTIONAL = (
    "hydra",
    "omegaconf",
    "tqdm",
    "matplotlib",
    "wandb",
    "vmas",
    "pettingzoo",
    "mpe2",
    "mujoco",
    "gymnasium",
    "gymnasium_robotics",
    "submitit",
    "rliable",
)


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, *, top_level_only: bool = False) -> set[str]:
    """The absolute module names ``path`` imports (``from x import y`` gives ``x`` and ``x.y``)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def package_modules() -> dict[str, Path]:
    return {module_name(path): path for path in PACKAGE.rglob("*.py")}


def test_import_torchrl_pmic_loads_no_optional_dependency_and_not_the_runner():
    # beyond what the parts of torchrl the plugin uses load themselves (tqdm; mujoco where installed)
    code = (
        "import sys, torch, tensordict, torchrl.data, torchrl.envs, torchrl.modules, torchrl.objectives; "
        "before = set(sys.modules); import torchrl_pmic; "
        f"print(sorted(m for m in set(sys.modules) - before if m.split('.')[0] in {OPTIONAL!r} "
        f"or m.startswith({WING!r})))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_nothing_outside_the_wing_imports_it_or_what_only_it_may_use():
    for name, path in package_modules().items():
        if name.startswith(WING):
            continue
        used = imports(path)
        assert not {m for m in used if m.startswith(WING)}, f"{name} imports the runner wing"
        if not name.startswith("torchrl_pmic.envs"):  # env factories load their simulator when called
            heavy = {m for m in used if m.split(".")[0] in OPTIONAL}
            assert not heavy, f"{name} imports {sorted(heavy)}"


def scripts() -> set[str]:
    """The reproduction side's scripts, by the name a script would import another by."""
    return {path.stem for path in (ROOT / "benchmarks").glob("*.py")}


def test_nothing_installed_or_run_imports_the_reproduction_side():
    reproduction_side = {"reproduction", *scripts()}
    for path in [*PACKAGE.rglob("*.py"), *(ROOT / "examples").glob("*.py")]:
        used = {m.split(".")[0] for m in imports(path)}
        assert not used & reproduction_side, f"{path.relative_to(ROOT)} imports {sorted(used & reproduction_side)}"
    # the install's packages are torchrl_pmic's alone: an environment without benchmarks/ on its path has none
    code = "import importlib.util; print(importlib.util.find_spec('reproduction'))"
    found = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert found.stdout.strip() == "None"


def test_the_commit_check_leaves_out_only_paths_no_longer_in_the_package():
    from torchrl_pmic.experiments.provenance import NOT_RUN

    assert NOT_RUN and not [path for path in NOT_RUN if (ROOT / path).exists()]


def test_the_package_has_no_import_cycle():
    modules = package_modules()
    graph = {
        name: {m for m in imports(path, top_level_only=True) if m in modules} - {name} for name, path in modules.items()
    }
    done, active = set(), []

    def visit(name):
        if name in active:
            raise AssertionError(f"import cycle: {' -> '.join(active[active.index(name) :] + [name])}")
        if name in done:
            return
        active.append(name)
        for other in graph[name]:
            visit(other)
        active.pop()
        done.add(name)

    for name in graph:
        visit(name)


def test_scripts_and_tests_import_packages_never_a_file_by_path():
    modules = package_modules()
    for path in [
        *(ROOT / "benchmarks").glob("*.py"),
        *SHARED.rglob("*.py"),
        *(ROOT / "tests").glob("*.py"),
        *(ROOT / "examples").glob("*.py"),
    ]:
        if path == Path(__file__):
            continue
        text = path.read_text()
        assert "spec_from_file_location" not in text and "sys.path.insert" not in text, path.name
        used = imports(path)
        ours = {m for m in used if m.split(".")[0] == "torchrl_pmic"}
        private = {m for m in ours if any(part.startswith("_") for part in m.split(".")[1:])}
        assert not private, f"{path.name} imports private names {sorted(private)}"
        assert all(m in modules or m.rsplit(".", 1)[0] in modules for m in ours), f"{path.name}: {sorted(ours)}"


def shared_modules() -> dict[str, Path]:
    """The shared package's modules by the names the scripts import them by (``reproduction.campaign``)."""
    names = {}
    for path in SHARED.rglob("*.py"):
        parts = path.relative_to(SHARED.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def test_scripts_share_the_reproduction_module_and_never_import_each_other():
    shared = shared_modules()
    for path in [*(ROOT / "benchmarks").glob("*.py"), *shared.values()]:
        used = imports(path)
        assert not {m.split(".")[0] for m in used} & scripts(), f"{path.name} imports a benchmark script"
        mine = {m for m in used if m.split(".")[0] == "reproduction"}
        assert all(m in shared or m.rsplit(".", 1)[0] in shared for m in mine), f"{path.name}: {sorted(mine)}"
