"""Running an example as a user does: ``python examples/<example>.py <overrides>`` with tiny
overrides, and its summary line.

Each run is a process of its own. On Linux it is forked from this test worker's fork server
(``tests/fork_server.py``), which has imported torch, TorchRL, tensordict and Hydra once: a fresh
interpreter spends 3-5 s of CPU on those imports per run, more than most tiny runs train.
Elsewhere, or with ``PMIC_TESTS_FRESH_INTERPRETERS=1``, every run starts a fresh interpreter, and
so does a run whose environment differs from the server's in what only an interpreter's start
reads (``PYTHON*``, ``OMP_*``, ``MKL_*``, ``MALLOC_*``, ``GLIBC_TUNABLES``, ``LD_*``). The tests
that signal or kill a run start it with :class:`subprocess.Popen`, and the test of two runs'
determinism asks for fresh interpreters (forked children share numpy's global random state and
Python's hash seed).
"""

import atexit
import json
import os
import runpy
import select
import signal
import subprocess
import sys
import tempfile
from functools import cache
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parents[1]


@cache
def example_module(name: str) -> SimpleNamespace:
    """``examples/<name>.py``'s module-level names: its builders and keys (``make_maddpg``, ``ACTION``, ...).

    The examples are scripts, not a package: the file is run as a module named ``name``, so that its
    ``main()`` does not run (runpy, as ``tests/fork_server.py`` runs the examples themselves).
    """
    return SimpleNamespace(**runpy.run_path(str(ROOT / "examples" / f"{name}.py"), run_name=name))


# small enough for seconds per run, large enough that every part (updates, routing, bonus) runs
TINY = [
    "env.num_envs=8",
    "collector.frames_per_batch=400",
    "train.batch_size=64",
    "train.replay_size=10000",
    "train.warmup_frames=0",
    "pmic.warmup_transitions=0",
    "pmic.positive_capacity=100",
    "pmic.negative_capacity=100",
    "pmic.batch_size=64",
    "eval.episodes=2",
    "eval.interval_frames=800",
    "checkpoint.interval_frames=0",
    "progress=false",
]


def run_example(tmp_path, example: str, *overrides, name="run", check=True, tiny=True, fresh=False):
    """Runs ``examples/<example>.py`` into ``tmp_path / name`` (``fresh``: in a fresh interpreter);
    returns ``(result, run_dir)``."""
    run_dir = tmp_path / name
    result = run_python(
        [str(ROOT / "examples" / f"{example}.py"), *(TINY if tiny else []), *overrides, f"hydra.run.dir={run_dir}"],
        env={**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"},
        cwd=tmp_path,
        fresh=fresh,
    )
    if check:
        assert result.returncode == 0, result.stderr[-3000:]
    return result, run_dir


def summary(result) -> dict:
    """The ``summary: key=value ...`` line an example prints last, as a dict of strings."""
    line = next(line for line in result.stdout.splitlines() if line.startswith("summary: "))
    return dict(item.split("=", 1) for item in line[len("summary: ") :].split(" "))


# ---------------------------------------------------------------- the fork server
#: prefixes of environment variables that an interpreter's start or the server's imports read (those known; a partial
#: list): a run that sets one otherwise than the server's environment gets a fresh interpreter
READ_AT_START = (
    "PYTHON", "OMP_", "MKL_", "KMP_", "OPENBLAS_", "MALLOC_", "GLIBC_TUNABLES", "LD_", "LANG", "LC_",
    "TORCH", "PYTORCH_", "MPL", "RL_", "VERBOSE", "LAZY_LEGACY_OP",
)  # fmt: skip
_server: subprocess.Popen | None = None
_server_start_env: dict[str, str] = {}  # the server's values of READ_AT_START's variables
_server_log = None  # the server's stderr, for the message if it fails


def run_python(
    args: list[str], *, env: dict[str, str], cwd, timeout: float = 300, fresh: bool = False
) -> subprocess.CompletedProcess:
    """``subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=cwd,
    timeout=timeout)``; a script (``args[0]`` a ``.py`` file) is forked from the fork server
    instead of started in a fresh interpreter, where it may be (the module's docstring) and
    unless ``fresh``."""
    command = [sys.executable, *map(str, args)]
    if fresh or not _may_fork(command, env, cwd):
        return subprocess.run(command, capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout)
    server, pid = _fork_server(env), None
    with tempfile.TemporaryDirectory(prefix="fork-run-") as tmp:
        out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
        request = {"argv": command[1:], "cwd": str(cwd), "env": env, "stdout": str(out), "stderr": str(err)}
        try:
            server.stdin.write((json.dumps(request) + "\n").encode())
            server.stdin.flush()
            pid = _answer(server, 60)["pid"]
            returncode = _answer(server, timeout)["returncode"]
        except BaseException as error:  # a timeout, Ctrl-C, a server that failed: the run and the server go
            _stop_server(pid)
            if isinstance(error, subprocess.TimeoutExpired):
                raise subprocess.TimeoutExpired(command, timeout, out.read_text(), err.read_text()) from None
            raise
        return subprocess.CompletedProcess(command, returncode, out.read_text(), err.read_text())


def _may_fork(command: list[str], env: dict[str, str], cwd) -> bool:
    if not sys.platform.startswith("linux"):  # macOS's system libraries do not all survive a fork; Windows has none
        return False
    if os.environ.get("PMIC_TESTS_FRESH_INTERPRETERS") == "1" or not command[1].endswith(".py"):
        return False
    if not Path(cwd).is_dir() or not Path(command[1]).is_file():  # subprocess.run's own error, or Python's
        return False
    return _server is None or _server.poll() is not None or _start_env(env) == _server_start_env


def _start_env(env: dict[str, str]) -> dict[str, str]:
    return {name: value for name, value in env.items() if name.startswith(READ_AT_START)}


def _fork_server(env: dict[str, str]) -> subprocess.Popen:
    """This worker's fork server, started with ``env`` on first use."""
    global _server, _server_start_env, _server_log
    if _server is None or _server.poll() is not None:
        if _server_log is not None:
            _server_log.close()
        _server_start_env, _server_log = _start_env(env), tempfile.TemporaryFile()
        _server = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "fork_server.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=_server_log,
            env=env,
            cwd=ROOT,
            bufsize=0,
        )
        if _line(_server, 300) != b"ready":
            raise RuntimeError(f"tests/fork_server.py did not start: {_server_stderr()}")
    return _server


@atexit.register
def _stop_server(pid: int | None = None) -> None:
    """Kills the run ``pid`` (if given) and the server: a worker's exit, or a run that did not end as asked."""
    global _server
    for process in (pid, None if _server is None else _server.pid):
        if process is not None:
            try:
                os.kill(process, signal.SIGKILL)
            except ProcessLookupError:
                pass
    if _server is not None:
        _server.wait()
        _server = None


def _answer(server: subprocess.Popen, timeout: float) -> dict:
    line = _line(server, timeout)
    if not line:
        raise RuntimeError(f"tests/fork_server.py ended: {_server_stderr()}")
    return json.loads(line)


def _line(server: subprocess.Popen, timeout: float) -> bytes:
    """One line of the server's answers, read unbuffered so that ``select`` sees what is still to come."""
    fd, line = server.stdout.fileno(), b""
    while not line.endswith(b"\n"):
        if not select.select([fd], [], [], timeout)[0]:
            raise subprocess.TimeoutExpired("tests/fork_server.py", timeout)
        byte = os.read(fd, 1)
        if not byte:
            break
        line += byte
    return line.strip()


def _server_stderr() -> str:
    _server_log.seek(0)
    return _server_log.read().decode(errors="replace")[-3000:]
