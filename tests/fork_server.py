"""A Python process that imports the examples' libraries once and forks a child per script run.

``tests/example_runs.py`` starts one per test worker. A fresh interpreter pays about 3-5 s of
CPU for ``import torch``, TorchRL, tensordict, Hydra and VMAS before an example trains a single
frame, more than most of the tests' tiny runs take to train; a child forked from this process
has them already. The child then runs the script as ``python <script> <args>`` would: its
``sys.argv``, ``sys.path[0]``, working directory, environment, stdin from ``/dev/null``, stdout
and stderr to the files asked for, ``runpy`` with ``__name__ == "__main__"``, an uncaught
exception's traceback on stderr and exit status 1 (a ``KeyboardInterrupt``: ended by SIGINT),
``atexit``'s handlers at the end.

Nothing here may run a torch operation before forking: OpenMP's threads do not survive a fork.

Protocol, one JSON object per line: the client sends ``{"argv", "cwd", "env", "stdout",
"stderr"}``; this process answers ``{"pid"}`` once the child is forked and ``{"returncode"}``
(negative: the signal that ended it, as :mod:`subprocess` gives it) once it has ended.
"""

from __future__ import annotations

import json
import os
import signal
import sys

PRELOAD = (
    "numpy",
    "torch",
    "tensordict",
    "tensordict.nn",
    "torchrl.collectors",
    "torchrl.data",
    "torchrl.envs",
    "torchrl.modules",
    "torchrl.objectives",
    "torchrl.objectives.multiagent.qmixer",
    "torchrl.record.loggers",
    "hydra",
    "omegaconf",
    "matplotlib",
    "tqdm",
    "vmas",
    "torchrl_pmic.experiments.maddpg",
    "torchrl_pmic.experiments.qmix",
    "torchrl_pmic.experiments.masac",
    "torchrl_pmic.experiments.run",
)


def run_script(request: dict) -> int:
    """In the forked child: ``python <argv>`` as a fresh interpreter would run it; its exit status."""
    import atexit
    import runpy
    import traceback

    for number, name in ((0, os.devnull), (1, request["stdout"]), (2, request["stderr"])):
        fd = os.open(name, os.O_RDONLY if number == 0 else os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(fd, number)
        os.close(fd)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    script = os.path.abspath(request["argv"][0])
    sys.argv = [script, *request["argv"][1:]]
    sys.path[0] = os.path.dirname(script)
    code = 0
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as exit_:
        if exit_.code is None or isinstance(exit_.code, int):
            code = exit_.code or 0
        else:
            print(exit_.code, file=sys.stderr)
            code = 1
    except BaseException as error:  # the traceback Python prints, from the script's own frames on
        frames = error.__traceback__
        while frames is not None and frames.tb_frame.f_code.co_filename != script:
            frames = frames.tb_next
        traceback.print_exception(type(error), error, frames or error.__traceback__)
        code = -signal.SIGINT if isinstance(error, KeyboardInterrupt) else 1
    try:
        atexit._run_exitfuncs()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    return code


def main() -> None:
    import importlib

    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except ImportError:  # an optional dependency this install lacks: the child imports what it needs
            pass
    answers = sys.stdout
    answers.write("ready\n")
    answers.flush()
    for line in sys.stdin:
        request = json.loads(line)
        answers.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                code = run_script(request)
            finally:
                if code == -signal.SIGINT:  # as Python ends on an uncaught KeyboardInterrupt: by the signal
                    signal.signal(signal.SIGINT, signal.SIG_DFL)
                    os.kill(os.getpid(), signal.SIGINT)
                os._exit(code)
        answers.write(json.dumps({"pid": pid}) + "\n")
        answers.flush()
        _, status = os.waitpid(pid, 0)
        returncode = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        answers.write(json.dumps({"returncode": returncode}) + "\n")
        answers.flush()


if __name__ == "__main__":
    main()
