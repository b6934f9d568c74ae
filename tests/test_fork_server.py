"""``example_runs.run_python``: a script forked from the fork server runs as a fresh interpreter runs it."""

import os
import sys
import textwrap

import pytest
from example_runs import run_python

SCRIPT = textwrap.dedent(
    """
    import atexit, os, sys
    atexit.register(lambda: print("atexit ran"))
    print("argv", sys.argv[1:], "name", __name__, "path0", os.path.basename(sys.path[0]))
    print("cwd", os.path.basename(os.getcwd()), "env", os.environ.get("PMIC_PROBE"), "stdin", repr(sys.stdin.read()))
    print("to stderr", file=sys.stderr)
    if sys.argv[1] == "raise":
        raise ValueError("raised by the script")
    sys.exit(int(sys.argv[1]))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server runs on Linux only")
@pytest.mark.parametrize("argument", ["0", "3", "raise"])
def test_a_forked_run_gives_what_a_fresh_interpreter_gives(tmp_path, monkeypatch, argument):
    folder = tmp_path / "scripts"
    folder.mkdir()
    script = folder / "probe.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0", "PMIC_PROBE": "seen"}
    forked = run_python([str(script), argument], env=env, cwd=tmp_path)
    monkeypatch.setenv("PMIC_TESTS_FRESH_INTERPRETERS", "1")
    fresh = run_python([str(script), argument], env=env, cwd=tmp_path)
    assert (forked.returncode, forked.stdout, forked.stderr) == (fresh.returncode, fresh.stdout, fresh.stderr)
    assert forked.returncode == {"0": 0, "3": 3, "raise": 1}[argument]
    assert forked.stdout.splitlines() == [
        f"argv ['{argument}'] name __main__ path0 scripts",
        f"cwd {tmp_path.name} env seen stdin ''",
        "atexit ran",
    ]
    assert forked.stderr.startswith("to stderr\n")
    assert ("ValueError: raised by the script" in forked.stderr) == (argument == "raise")
