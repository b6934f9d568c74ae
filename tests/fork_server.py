"""A Python process that imports the examples' libraries once and forks a child per script run.

``tests/example_runs.py`` starts one per test worker. A fresh interpreter pays about 3-5 s of
CPU for ``import torch``, TorchRL, tensordict and Hydra before an example trains a single frame,
more than most of the tests' tiny runs take to train; a child forked from this process
has them already. The child then runs the script much as ``python <script> <args>`` would: its
``sys.argv``, ``sys.path[0]``, working directory, environment, stdin from ``/dev/null``, stdout
and stderr to the files asked for, ``runpy`` with ``__name__ == "__main__"``, an uncaught
exception through ``sys.excepthook`` from the script's own frames and exit status 1 (a
``KeyboardInterrupt``: ended by SIGINT), ``atexit``'s handlers at the end, the warnings the
imports here showed written to its stderr first. It differs in what it inherits: the modules
in :data:`PRELOAD` already imported (so only modules every example imports are preloaded:
``rng.py`` looks in ``sys.modules`` for VMAS, which is left out), numpy's global random
state and Python's hash seed shared by all children (a test of two runs' determinism uses
fresh interpreters), and the signal dispositions this process started with (those a fresh
interpreter started from the same test worker gets).

Nothing here may start OpenMP's parallel work before forking: its threads do not survive a
fork. Importing does not (the example tests run forked examples).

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
    "tqdm",
    "torchrl_pmic.experiments.pmic",
    "torchrl_pmic.experiments.qmix",
    "torchrl_pmic.experiments.run",
)


def run_script(request: dict, shown: list[str]) -> tuple[int, bool]:
    """In the forked child: ``python <argv>`` as a fresh interpreter would run it; its exit status,
    and whether an uncaught ``KeyboardInterrupt`` ended it (``shown``: the imports' warnings)."""
    import atexit
    import runpy

    for number, name in ((0, os.devnull), (1, request["stdout"]), (2, request["stderr"])):
        fd = os.open(name, os.O_RDONLY if number == 0 else os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(fd, number)
        os.close(fd)
    sys.stderr.write("".join(shown))
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    script = os.path.abspath(request["argv"][0])
    sys.argv = [script, *request["argv"][1:]]
    sys.path[0] = os.path.dirname(os.path.realpath(script))
    code, interrupted = 0, False
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as exit_:
        if exit_.code is None or isinstance(exit_.code, int):
            code = exit_.code or 0
        else:
            print(exit_.code, file=sys.stderr)
            code = 1
    except BaseException as error:  # Python's report, from the script's own frames on
        frames = error.__traceback__
        while frames is not None and frames.tb_frame.f_code.co_filename != script:
            frames = frames.tb_next
        if frames is None and not isinstance(error, SyntaxError):
            frames = error.__traceback__
        sys.excepthook(type(error), error.with_traceback(frames), frames)
        code, interrupted = 1, isinstance(error, KeyboardInterrupt)
    try:
        atexit._run_exitfuncs()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    return code, interrupted


def main() -> None:
    import importlib
    import warnings

    with warnings.catch_warnings(record=True) as caught:  # the filters as they are: what Python would show
        for name in PRELOAD:
            try:
                importlib.import_module(name)
            except ImportError:  # an optional dependency this install lacks: the child imports what it needs
                pass
    shown = [warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line) for w in caught]
    answers = sys.stdout
    answers.write("ready\n")
    answers.flush()
    for line in sys.stdin:
        request = json.loads(line)
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            code, interrupted = 1, False
            try:
                code, interrupted = run_script(request, shown)
            finally:
                if interrupted:  # as Python ends on an uncaught KeyboardInterrupt: by the signal
                    signal.signal(signal.SIGINT, signal.SIG_DFL)
                    os.kill(os.getpid(), signal.SIGINT)
                os._exit(code)
        answers.write(json.dumps({"pid": pid}) + "\n")
        answers.flush()
        _, status = os.waitpid(pid, 0)
        answers.write(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}) + "\n")
        answers.flush()


if __name__ == "__main__":
    main()
