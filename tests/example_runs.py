"""Running an example as a user does: ``python examples/<example>.py <overrides>`` with tiny
overrides, and its summary line.

Each run is a process of its own. On Linux it is forked from this test worker's fork server
(``tests/fork_server.py``), which has imported torch, TorchRL, Hydra and VMAS once: a fresh
interpreter spends 3-5 s of CPU on those imports per run, more than most tiny runs train.
Elsewhere, or with ``PMIC_TESTS_FRESH_INTERPRETERS=1``, every run starts a fresh interpreter, and
so does a run whose environment differs from the server's in what only an interpreter's start
reads (``PYTHON*``, ``OMP_*``, ``MKL_*``, ``MALLOC_*``, ``GLIBC_TUNABLES``, ``LD_*``). The tests
that signal or kill a run start it with :class:`subprocess.Popen`, a fresh interpreter.
"""

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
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


def run_example(tmp_path, example: str, *overrides, name="run", check=True, tiny=True):
    """Runs ``examples/<example>.py`` into ``tmp_path / name``; returns ``(result, run_dir)``."""
    run_dir = tmp_path / name
    result = run_python(
        [str(ROOT / "examples" / f"{example}.py"), *(TINY if tiny else []), *overrides, f"hydra.run.dir={run_dir}"],
        env={**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"},
        cwd=tmp_path,
    )
    if check:
        assert result.returncode == 0, result.stderr[-3000:]
    return result, run_dir


def summary(result) -> dict:
    """The ``summary: key=value ...`` line an example prints last, as a dict of strings."""
    line = next(line for line in result.stdout.splitlines() if line.startswith("summary: "))
    return dict(item.split("=", 1) for item in line[len("summary: ") :].split(" "))


# ---------------------------------------------------------------- the fork server
#: environment variables that only an interpreter's start reads: a run that sets them otherwise than the server gets a
#: fresh interpreter
READ_AT_START = ("PYTHON", "OMP_", "MKL_", "MALLOC_", "GLIBC_TUNABLES", "LD_")
_server: subprocess.Popen | None = None
_server_env: dict[str, str] = {}
_server_log = None  # the server's stderr, for the message if it fails


def run_python(args: list[str], *, env: dict[str, str], cwd, timeout: float = 300) -> subprocess.CompletedProcess:
    """``subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=cwd,
    timeout=timeout)``; a script (``args[0]`` a ``.py`` file) is forked from the fork server
    instead of started in a fresh interpreter, where it may be (the module's docstring)."""
    command = [sys.executable, *map(str, args)]
    start_env = {name: value for name, value in env.items() if name.startswith(READ_AT_START)}
    server = None if os.environ.get("PMIC_TESTS_FRESH_INTERPRETERS") == "1" else _fork_server(env)
    if server is None or not command[1].endswith(".py") or start_env != _server_start_env():
        return subprocess.run(command, capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout)
    with tempfile.TemporaryDirectory(prefix="fork-run-") as tmp:
        out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
        request = {"argv": command[1:], "cwd": str(cwd), "env": env, "stdout": str(out), "stderr": str(err)}
        server.stdin.write((json.dumps(request) + "\n").encode())
        server.stdin.flush()
        pid = _answer(server, 60)["pid"]
        try:
            returncode = _answer(server, timeout)["returncode"]
        except subprocess.TimeoutExpired:
            os.kill(pid, signal.SIGKILL)
            _answer(server, 60)
            raise subprocess.TimeoutExpired(command, timeout, out.read_text(), err.read_text()) from None
        return subprocess.CompletedProcess(command, returncode, out.read_text(), err.read_text())


def _server_start_env() -> dict[str, str]:
    return {name: value for name, value in _server_env.items() if name.startswith(READ_AT_START)}


def _fork_server(env: dict[str, str]) -> subprocess.Popen | None:
    """This worker's fork server, started with ``env`` on first use; ``None`` but on Linux (macOS's system
    libraries do not all survive a fork, and Windows has none)."""
    global _server, _server_env, _server_log
    if not sys.platform.startswith("linux"):
        return None
    if _server is None or _server.poll() is not None:
        _server_env, _server_log = dict(env), tempfile.TemporaryFile()
        _server = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "fork_server.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=_server_log,
            env=_server_env,
            cwd=ROOT,
            bufsize=0,
        )
        line = _line(_server, 300)
        if line != b"ready":
            raise RuntimeError(f"tests/fork_server.py did not start: {_server_stderr()}")
    return _server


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
