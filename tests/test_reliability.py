"""A run that is killed resumes exactly; a kill while saving never breaks the latest checkpoint;
the same seed gives the same logs."""

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch

pytest.importorskip("hydra")
pytest.importorskip("vmas")

from example_runs import ROOT, TINY, run_example, run_python  # noqa: E402
from test_example import run  # noqa: E402

EXAMPLE = ROOT / "examples" / "maddpg_pmic.py"


def latest_frames(run_dir: Path) -> int:
    pointer = run_dir / "checkpoints" / "latest"
    try:
        return int(pointer.read_text().split("_")[-1])
    except (FileNotFoundError, ValueError):
        return 0


def test_sigkill_then_resume_equals_an_uninterrupted_run(tmp_path):
    schedule = ["total_frames=4000", "checkpoint.interval_frames=800", "checkpoint.keep=10"]
    _, straight = run(tmp_path, *schedule, name="straight")

    killed = tmp_path / "killed"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(
        [sys.executable, str(EXAMPLE), *TINY, *schedule, f"hydra.run.dir={killed}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
        cwd=tmp_path,
    )
    deadline = time.monotonic() + 240
    while latest_frames(killed) < 1600 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert 1600 <= latest_frames(killed) < 4000

    run(tmp_path, *schedule, f"resume={killed}", name="resumed")
    a = torch.load(straight / "checkpoints/frames_000000004000/state.pt", weights_only=True)
    b = torch.load(killed / "checkpoints/frames_000000004000/state.pt", weights_only=True)
    for part in ("loss", "mi_loss", "policy", "actor_optim", "critic_optim", "mi_optim"):
        for key, value in a[part].items():
            if isinstance(value, torch.Tensor):
                torch.testing.assert_close(value, b[part][key], rtol=0, atol=0, equal_nan=True)
    assert a["eval_history"] == b["eval_history"]


SAVER = textwrap.dedent(
    """
    import sys, time, torch
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl_pmic.experiments import checkpoint
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(200_000))
    checkpoint.compact_storage_checkpoints(rb)
    rb.extend(TensorDict({"x": torch.randn(200_000, 64)}, [200_000]))
    frames = 1
    start = time.perf_counter()
    checkpoint.save_checkpoint(sys.argv[1], frames, {"frames": frames}, rb, keep=1)
    print("first", time.perf_counter() - start, flush=True)
    while True:
        frames += 1
        checkpoint.save_checkpoint(sys.argv[1], frames, {"frames": frames}, rb, keep=1)
    """
)


def test_a_kill_while_saving_leaves_a_loadable_latest_checkpoint(tmp_path):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_pmic.experiments import checkpoint

    interrupted = 0
    for attempt, fraction in enumerate((0.2, 0.5, 0.8, 1.3)):
        directory = tmp_path / f"ckpt{attempt}"
        process = subprocess.Popen(
            [sys.executable, "-c", SAVER, str(directory)],
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
        )
        line = ""
        while not line.startswith("first"):  # TorchRL logs to stdout too
            line = process.stdout.readline()
            assert line, "the saver died before its first checkpoint"
        time.sleep(fraction * float(line.split()[1]))  # somewhere inside the next save (or the one after)
        process.send_signal(signal.SIGKILL)
        process.wait()
        interrupted += any(directory.glob(".tmp-*"))  # the kill landed inside a save
        buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(200_000))
        checkpoint.compact_storage_checkpoints(buffer)
        state = checkpoint.load_checkpoint(directory, buffer)
        assert state["frames"] >= 1 and len(buffer) == 200_000
    assert interrupted, "no kill landed inside a save: the test proved nothing"


def test_a_run_keeps_one_checkpoint_by_default(tmp_path):
    _, run_dir = run_example(tmp_path, "maddpg_pmic", "total_frames=1600", "checkpoint.interval_frames=400")
    kept = sorted(path.name for path in (run_dir / "checkpoints").glob("frames_*"))
    assert kept == ["frames_000000001600"]  # 400, 800 and 1200 were written and went as the next one came


def test_same_seed_same_logs(tmp_path):
    # fresh interpreters: forked runs would share numpy's global random state and Python's hash seed
    _, first = run_example(tmp_path, "maddpg_pmic", "total_frames=1200", name="first", fresh=True)
    _, second = run_example(tmp_path, "maddpg_pmic", "total_frames=1200", name="second", fresh=True)
    scalars = lambda d: {p.relative_to(d): p.read_text() for p in (d / "logs").rglob("*.csv")}  # noqa: E731
    a, b = scalars(first), scalars(second)
    assert a.keys() == b.keys() and len(a) > 10
    timing = {key for key in a if key.parts[-2] == "perf"}  # frames/s is a wall-clock measurement
    assert timing and all(a[key] == b[key] for key in a.keys() - timing)


# ---------------------------------------------------------------- stopping with a signal, and resuming
def start(tmp_path: Path, run_dir: Path, *overrides: str) -> subprocess.Popen:
    """The example with the tiny settings, in the background (as a user's terminal runs it)."""
    return subprocess.Popen(
        [sys.executable, str(EXAMPLE), *TINY, *overrides, f"hydra.run.dir={run_dir}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"},
        cwd=tmp_path,
        # a shell's background job (`pytest ... &`) ignores SIGINT, and the child would inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def logged_batches(run_dir: Path) -> int:
    try:
        return len((run_dir / "logs/maddpg_pmic/scalars/train/return.csv").read_text().splitlines())
    except FileNotFoundError:
        return 0


def wait_for(process: subprocess.Popen, ready, what: str) -> None:
    deadline = time.monotonic() + 300
    while not ready() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert process.poll() is None, f"the run ended before {what}: {process.communicate()[1][-2000:]}"


def same_training_state(a: Path, b: Path) -> None:
    first, second = (torch.load(path, weights_only=True) for path in (a, b))
    for part in ("loss", "mi_loss", "policy", "actor_optim", "critic_optim", "mi_optim"):
        for key, value in first[part].items():
            if isinstance(value, torch.Tensor):
                torch.testing.assert_close(value, second[part][key], rtol=0, atol=0, equal_nan=True)
    assert first["eval_history"] == second["eval_history"]


def test_ctrl_c_finishes_the_batch_writes_checkpoint_curve_summary_and_the_command_that_continues(tmp_path):
    stopped = tmp_path / "stopped"
    process = start(tmp_path, stopped, "total_frames=2800")  # checkpoint.interval_frames=0: at the end only
    wait_for(process, lambda: logged_batches(stopped) >= 2, "it could be stopped")
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=300)
    assert process.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "SIGINT: stopping once this batch's updates finish" in err
    stopped_line, last = out.strip().splitlines()[-2:]
    assert stopped_line.startswith("stopped by SIGINT at ") and last.startswith("continue with: "), out[-2000:]
    frames = int(stopped_line.split(" at ")[1].split()[0])
    assert 800 <= frames < 2800 and frames % 400 == 0
    # the checkpoint the stop wrote, the curve and the summary so far
    assert latest_frames(stopped) == frames and f"checkpoint {stopped}/checkpoints/frames_{frames:012d}" in stopped_line
    info = json.loads((stopped / "summary.json").read_text())
    assert info["frames"] == frames and info["stopped_by"] == "SIGINT"
    assert (stopped / "learning_curve.png").stat().st_size > 1000
    overrides = (stopped / ".hydra/overrides.yaml").read_text()

    # an uninterrupted run with a checkpoint where the stop came (a checkpoint starts a new collector)
    _, straight = run(tmp_path, "total_frames=2800", f"checkpoint.interval_frames={frames}", name="straight")
    # the printed command continues it: its own options (the tiny settings), in its own folder
    command = shlex.split(last.split("continue with: ", 1)[1])
    assert command[1:] == [str(EXAMPLE), f"resume={stopped}"]
    resumed = run_python(
        [*command[1:], f"checkpoint.interval_frames={frames}"],  # an interval may change
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        cwd=tmp_path,
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    info = json.loads((stopped / "summary.json").read_text())
    assert info["frames"] == 2800 and "stopped_by" not in info and info["run_dir"] == str(stopped)
    assert info["resumes"] == [{"frames": frames, "changed": {"checkpoint.interval_frames": [0, frames]}}]
    same_training_state(
        straight / "checkpoints/frames_000000002800/state.pt", stopped / "checkpoints/frames_000000002800/state.pt"
    )
    rows = (stopped / "logs/maddpg_pmic/scalars/train/return.csv").read_text().splitlines()
    assert [int(row.split(",")[0]) for row in rows] == list(range(400, 2801, 400))  # one curve, no seam
    assert (stopped / ".hydra/overrides.yaml").read_text() == overrides  # the run's record as it was made
    assert not (tmp_path / "outputs").exists()  # the resume made no folder of its own


def test_sigterm_stops_the_same_way(tmp_path):
    term = tmp_path / "term"
    process = start(tmp_path, term, "total_frames=4000")
    wait_for(process, lambda: logged_batches(term) >= 1, "SIGTERM")
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=300)
    assert process.returncode == 143 and "Traceback" not in err, err[-2000:]
    assert out.strip().splitlines()[-2].startswith("stopped by SIGTERM at ")  # then "continue with: ..."
    assert json.loads((term / "summary.json").read_text())["stopped_by"] == "SIGTERM"


# The example with Ctrl-C pressed at chosen points, from inside the run (no race with its speed): after the batch
# that ends at `at_frames` (its checkpoint written), as finish() is called, and after it (as the process exits).
SIGNALLED = textwrap.dedent(
    """
    import os, runpy, signal, sys, time
    from torchrl_pmic.experiments.run import Run
    at_frames, at_batch, at_finish, at_exit = map(int, sys.argv[1:5])
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (pytest's children may ignore it)

    def press(count):
        for _ in range(count):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # its handler runs before the next press

    original_end_batch, original_finish = Run.end_batch, Run.finish

    def end_batch(run, *args, **kwargs):
        original_end_batch(run, *args, **kwargs)
        if run.frames == at_frames:
            press(at_batch)

    def finish(run, **extra):
        press(at_finish)
        try:
            return original_finish(run, **extra)
        finally:
            press(at_exit)

    Run.end_batch, Run.finish = end_batch, finish
    sys.argv = sys.argv[5:]
    runpy.run_path(sys.argv[0], run_name="__main__")
    """
)


def signalled_run(tmp_path, run_dir, *overrides, at_frames=-1, at_batch=0, at_finish=0, at_exit=0):
    presses = [str(count) for count in (at_frames, at_batch, at_finish, at_exit)]
    return subprocess.run(
        [sys.executable, "-c", SIGNALLED, *presses, str(EXAMPLE), *TINY, *overrides, f"hydra.run.dir={run_dir}"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
        env={**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"},
    )  # fmt: skip


def again_line(run_dir: Path, frames: int) -> str:
    kept = run_dir / "checkpoints" / f"frames_{frames:012d}"
    return f"SIGINT again: stopped at once; the last checkpoint, {kept}, is intact"


def test_a_second_ctrl_c_stops_at_once_and_keeps_the_last_checkpoint(tmp_path):
    from torchrl_pmic.experiments import checkpoint

    twice = tmp_path / "twice"
    result = signalled_run(
        tmp_path, twice, "total_frames=4000", "checkpoint.interval_frames=400", at_frames=1200, at_batch=2
    )
    assert result.returncode == 130 and "Traceback" not in result.stderr, result.stderr[-2000:]
    assert again_line(twice, 1200) in result.stderr
    state = checkpoint.read_state(twice)  # the last checkpoint is whole, and nothing else was written
    assert state["frames"] == 1200 and checkpoint.latest_checkpoint(twice).name == "frames_000000001200"
    assert not (twice / "summary.json").exists()


def test_ctrl_c_once_the_loop_has_ended_lets_the_run_finish_and_a_second_stops_at_once(tmp_path):
    # between the loop's end and the process's, Ctrl-C found Python's default handler: "stopped by
    # Ctrl-C before training began: nothing was written to continue from", after training
    once = tmp_path / "once"
    result = signalled_run(tmp_path, once, "total_frames=800", at_finish=1)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr[-2000:]
    finishing = "SIGINT: the run is finishing: writing the curve and the summary (Ctrl-C again stops at once)"
    assert finishing in result.stderr and "before training began" not in result.stderr
    info = json.loads((once / "summary.json").read_text())
    assert info["frames"] == 800 and "stopped_by" not in info

    twice = tmp_path / "twice"
    result = signalled_run(tmp_path, twice, "total_frames=800", at_finish=2)
    assert result.returncode == 130 and again_line(twice, 800) in result.stderr, result.stderr[-2000:]
    assert not (twice / "summary.json").exists()

    # stopped by Ctrl-C, then Ctrl-C again as the process exits (after the "stopped by" line)
    exiting = tmp_path / "exiting"
    result = signalled_run(tmp_path, exiting, "total_frames=4000", at_frames=400, at_batch=1, at_exit=1)
    assert result.returncode == 130 and again_line(exiting, 400) in result.stderr, result.stderr[-2000:]
    assert result.stdout.strip().splitlines()[-2].startswith("stopped by SIGINT at 400 of 4000 frames")
    assert json.loads((exiting / "summary.json").read_text())["stopped_by"] == "SIGINT"

    # finished, then Ctrl-C as the process exits (the run's handlers given back): it says what was written
    finished = tmp_path / "finished"
    result = signalled_run(tmp_path, finished, "total_frames=800", at_exit=1)
    assert result.returncode == 130 and "Traceback" not in result.stderr, result.stderr[-2000:]
    said = f"stopped by Ctrl-C after the run in {finished} had finished, its curve and summary written"
    assert result.stderr.strip().splitlines()[-1] == f"{said}; no training was under way"
    assert json.loads((finished / "summary.json").read_text())["frames"] == 800


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A finished run of 800 frames, on the tiny settings (each test copies it)."""
    folder = tmp_path_factory.mktemp("made")
    return run(folder, "total_frames=800", name="run")[1]


def copied(made: Path, to: Path) -> Path:
    shutil.copytree(made, to, symlinks=True)
    return to


def resume(tmp_path: Path, *overrides: str):
    """``python examples/maddpg_pmic.py <overrides>``, as a user types it: no tiny settings, no run directory."""
    return run_python(
        [str(EXAMPLE), *overrides], env={**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}, cwd=tmp_path
    )


def test_resume_keeps_the_runs_own_options_and_refuses_one_that_changes_what_it_computes(tmp_path, made):
    runs = copied(made, tmp_path / "run")
    before = {path: path.read_bytes() for path in runs.rglob("*") if path.is_file()}
    refused = resume(tmp_path, f"resume={runs}", "pmic.alpha=0.5", "seed=4")
    assert refused.returncode == 1 and "Traceback" not in refused.stderr
    assert refused.stderr.strip() == (
        f"error: resume={str(runs)!r}: seed=4, pmic.alpha=0.5 would change what the run computes (the run has "
        f"seed=0, pmic.alpha=0.0001); leave them out to continue the run as it was made, or start a new run"
    )
    # another environment: one line naming both
    refused = resume(tmp_path, f"resume={runs}", "env=predator_prey")
    assert refused.returncode == 1 and len(refused.stderr.strip().splitlines()) == 1
    assert "the checkpoint was made on another environment: the run's is vmas_simple_spread" in refused.stderr
    assert "this command asks for predator_prey" in refused.stderr
    assert {path: path.read_bytes() for path in runs.rglob("*") if path.is_file()} == before  # nothing touched
    assert not (tmp_path / "outputs").exists()
    # what extends or observes the run is accepted and recorded; the rest is the run's own (its 8 envs)
    resumed = resume(tmp_path, f"resume={runs}", "total_frames=1200", "progress=false")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    info = json.loads((runs / "summary.json").read_text())
    assert info["frames"] == 1200 and info["run_dir"] == str(runs)
    assert info["resumes"] == [{"frames": 800, "changed": {"total_frames": [800, 1200]}}]
    state = torch.load(runs / "checkpoints/frames_000000001200/state.pt", weights_only=True)
    assert state["config"]["env"]["num_envs"] == 8 and state["config"]["total_frames"] == 1200
    from torchrl_pmic.experiments.config import load_run_config

    assert load_run_config(runs).total_frames == 1200 and load_run_config(runs).resume is None
    assert not (tmp_path / "outputs").exists()


def test_a_copied_or_moved_run_resumes_in_the_folder_given_to_resume(tmp_path, made):
    original = copied(made, tmp_path / "original")
    copy = copied(original, tmp_path / "copy")
    original.rename(tmp_path / "moved")
    resumed = resume(tmp_path, f"resume={copy}", "total_frames=1200")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert not original.exists()  # not recreated where the run was made
    assert json.loads((copy / "summary.json").read_text())["run_dir"] == str(copy)
    assert json.loads((tmp_path / "moved/summary.json").read_text())["frames"] == 800  # the original untouched
    assert latest_frames(copy) == 1200 and latest_frames(tmp_path / "moved") == 800
    rows = (copy / "logs/maddpg_pmic/scalars/eval/return.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in rows] == ["0", "800", "1200"]  # the logs in one folder, no seam
