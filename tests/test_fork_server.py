"""``example_runs.run_python``: a script forked from the fork server runs as a fresh interpreter runs it."""

import os
import signal
import subprocess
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
    if sys.argv[1] == "interrupt":
        raise KeyboardInterrupt
    if sys.argv[1] == "sleep":
        import time
        time.sleep(60)
    sys.exit(int(sys.argv[1]))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server runs on Linux only")
@pytest.mark.parametrize("argument", ["0", "3", "raise", "interrupt"])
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
    assert forked.returncode == {"0": 0, "3": 3, "raise": 1, "interrupt": -signal.SIGINT}[argument]
    assert forked.stdout.splitlines() == [  # atexit's handlers run even after an uncaught exception
        f"argv ['{argument}'] name __main__ path0 scripts",
        f"cwd {tmp_path.name} env seen stdin ''",
        "atexit ran",
    ]
    assert forked.stderr.startswith("to stderr\n")
    assert ("ValueError: raised by the script" in forked.stderr) == (argument == "raise")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork server runs on Linux only")
def test_a_run_past_its_timeout_is_killed_and_the_next_one_runs(tmp_path):
    script = tmp_path / "probe.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    with pytest.raises(subprocess.TimeoutExpired) as timed_out:
        run_python([str(script), "sleep"], env=env, cwd=tmp_path, timeout=2)
    assert timed_out.value.output.startswith("argv ['sleep']")  # what it wrote before, as subprocess.run gives it
    assert run_python([str(script), "3"], env=env, cwd=tmp_path).returncode == 3
    missing = run_python([str(tmp_path / "no_such_script.py")], env=env, cwd=tmp_path)
    assert missing.returncode == 2 and "can't open file" in missing.stderr  # Python's own answer
