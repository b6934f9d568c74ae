"""Torch's threads: one by default (a launcher's cpus_per_task where it sets one), and a note where more
are set than the cores other work leaves free."""

import subprocess
import sys
import time

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_pmic.experiments.config import MADDPGExperimentConfig
from torchrl_pmic.experiments.run import busy_cores, set_threads


@pytest.fixture
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_one_thread_by_default_and_the_option_wins(restore_threads, capsys):
    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    assert cfg.threads is None and set_threads(cfg) == 1 == torch.get_num_threads()
    cfg.threads = 2
    assert set_threads(cfg) == 2


def test_more_threads_than_free_cores_are_said_in_one_line(restore_threads, capsys):
    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.threads = 2
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        assert busy_cores() >= 0.8  # the spinner's core, at least
        set_threads(cfg)
    finally:
        spinner.kill()
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note: ")]
    assert len(lines) == 1 and lines[0].startswith("note: 2 torch threads, and other work keeps ")
    assert lines[0].endswith("the run may be several times slower; threads=1 avoids it")
    cfg.threads = 1
    set_threads(cfg)  # one thread: nothing to wait for
    assert "note:" not in capsys.readouterr().out
