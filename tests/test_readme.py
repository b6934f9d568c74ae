"""The README's "compose it in your own pipeline" example runs as written, and its key results are RESULTS.md's."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
RESULTS = README.parent / "docs" / "RESULTS.md"


def test_readme_starts_with_install_test_and_main_command():
    first_block = re.search(r"```bash\n(.*?)```", README.read_text(), re.S).group(1).splitlines()
    assert first_block[0].startswith("pip install torch==2.13.0")
    assert first_block[1].startswith("python -m pytest")


def test_readme_pipeline_example_runs():
    pytest.importorskip("vmas")
    code = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    namespace = {}
    exec(compile(code, str(README), "exec"), namespace)
    rb = namespace["rb"]
    assert len(rb) == 32 * 25 * 10
    assert len(rb.positive) > 0 and len(rb.negative) > 0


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
