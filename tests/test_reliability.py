"""A run that is killed resumes exactly; a kill while saving never breaks the latest checkpoint;
the same seed gives the same logs."""

import os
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

from example_runs import ROOT, TINY  # noqa: E402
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
    checkpoint.save_checkpoint(sys.argv[1], frames, {"frames": frames}, rb, keep=2)
    print("first", time.perf_counter() - start, flush=True)
    while True:
        frames += 1
        checkpoint.save_checkpoint(sys.argv[1], frames, {"frames": frames}, rb, keep=2)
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


def test_same_seed_same_logs(tmp_path):
    first_run, first = run(tmp_path, "total_frames=1200", name="first")
    _, second = run(tmp_path, "total_frames=1200", name="second")
    scalars = lambda d: {p.relative_to(d): p.read_text() for p in (d / "logs").rglob("*.csv")}  # noqa: E731
    a, b = scalars(first), scalars(second)
    assert a.keys() == b.keys() and len(a) > 10
    timing = {key for key in a if key.parts[-2] == "perf"}  # frames/s is a wall-clock measurement
    assert timing and all(a[key] == b[key] for key in a.keys() - timing)
