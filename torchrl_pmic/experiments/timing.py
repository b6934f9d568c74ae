"""Timing an example as a user runs it: a subprocess, and the training seconds its summary reports."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

__all__ = ["example_seconds"]

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def example_seconds(example: str, pmic: bool, frames: int, seed: int, overrides: tuple[str, ...] = ()) -> float:
    """One run of ``examples/<example>_pmic.py`` (VMAS simple_spread unless ``overrides`` say
    otherwise) without evaluation, checkpoints or logger; its own training seconds."""
    script = EXAMPLES / f"{example}_pmic.py"
    out = Path("outputs") / "overhead" / f"{example}-{'pmic' if pmic else 'plain'}"
    command = [
        sys.executable,
        str(script),
        f"pmic.enabled={str(pmic).lower()}",
        f"total_frames={frames}",
        f"seed={seed}",
        "eval.interval_frames=0",
        "checkpoint.enabled=false",
        "logger=none",
        "progress=false",
        f"hydra.run.dir={out}",
        *overrides,
    ]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{result.stderr[-2000:]}")
    line = next(line for line in result.stdout.splitlines() if line.startswith("summary: "))
    return float(dict(item.split("=", 1) for item in line.split()[1:])["train_seconds"])
