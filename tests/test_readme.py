"""The README's "compose it in your own pipeline" example runs as written."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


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
