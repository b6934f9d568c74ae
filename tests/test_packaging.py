"""The release: the package's modules importing without a circle."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "torchrl_pmic"


def _python(code: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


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
