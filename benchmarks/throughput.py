"""Training throughput (frames/s): TorchRL's own MADDPG script vs our example, side by side.

Three training runs are compared on the same workload:

1. TorchRL's multi-agent MADDPG script, ``sota-implementations/multiagent/maddpg_iddpg.py``
   as shipped inside the installed torchrl wheel (run from where it is installed, with a
   config built from ``benchmarks/torchrl_maddpg.yaml``; the wheel ships no yaml);
2. ``examples/maddpg_pmic.py`` with ``pmic.enabled=false`` (plain MADDPG);
3. ``examples/maddpg_pmic.py`` with ``pmic.enabled=true`` (PMIC-MADDPG).

The workload: VMAS simple_spread, 3 agents, 25-step episodes, E = frames_per_batch // 25
vectorised envs (TorchRL's rule), 256-cell depth-2 Tanh MLPs (TorchRL's script hard-codes
these sizes), minibatch ``--minibatch``, the same number of gradient steps per collected
frame, all on the CPU (GPUs are hidden from the subprocesses). TorchRL's script does
``epochs * (frames_per_batch // minibatch)`` gradient steps per collector batch; with the
defaults (5100, 1020, 6 epochs) that is 30 steps per batch: one per 170 frames on both sides.

The two sides cannot always collect identical batches, and the harness prints what each
one got:

* TorchRL's collector rounds frames_per_batch up to a multiple of E: 6144 with 245 envs
  becomes 26 * 245 = 6370 frames per batch (36 steps: one per ~177 frames, 5.65 per 1000).
* Our example wants whole episodes per batch (E * 25 = 6125) and an integer
  ``train.frames_per_update`` that divides it. The harness picks the divisor whose cadence is
  closest to TorchRL's: 175, i.e. 35 steps per 6125 frames, 5.71 per 1000 (1.1% more gradient
  steps than TorchRL's, so against us). Settings where both sides match exactly need
  frames_per_batch % 25 == 0 and minibatch % epochs == 0, e.g.
  ``--frames-per-batch 5100 --minibatch 1020 --epochs 6`` (one step per 170 frames on both).
* Replay buffer: TorchRL's script overwrites its ``buffer.memory_size`` with
  frames_per_batch, so it samples from the last batch only. Ours gets the same size by
  default (``train.replay_size``); ``--replay-size 1000000`` times our example's own 1e6
  buffer instead (about 10% slower here: a lazy storage that keeps growing).
* Networks: TorchRL's script has one switch, ``model.shared_parameters``, for its actors and
  its critic; the default here (true: one shared actor, one centralised critic) is matched
  by our ``model.share_actor_params=true`` (our critic is always one centralised network).
  With false TorchRL builds per-agent actors and three centralised critics, ours per-agent
  actors and one critic (``--torchrl-shared-parameters``).

How frames/s are measured: start-up (imports, env creation, JIT/first-call warm-up) must
not count, and TorchRL's script prints no timing of its own training loop. So each variant is run
twice as a subprocess, with ``--iters-a`` and ``--iters-b`` collector iterations and
everything else equal, and

    fps = (frames_b - frames_a) / (wall_b - wall_a)

from the wall-clock time of each whole subprocess. Our example is measured the same way.
For reference, two in-process figures from each long run are printed alongside: for
TorchRL, frames/s between the timestamps of its first and last "Iteration <i>" log lines;
for ours, the ``fps=`` of its ``summary:`` line (its training loop only). With
``--repeats N`` everything is run N times (the variants in a rotating order) and medians are
reported, with the ratios of each repeat alone.

    python benchmarks/throughput.py                        # defaults: 5100 frames/batch, mb 1020, 6 epochs
    python benchmarks/throughput.py --repeats 3            # medians of 3
    python benchmarks/throughput.py --skip-ours            # TorchRL's script only
    python benchmarks/throughput.py --frames-per-batch 2048 --minibatch 1024 --epochs 1 \\
        --iters-a 1 --iters-b 2                            # a quick smoke run
    python benchmarks/throughput.py --repeats 5 --reference-override model.fast_tanh=false \
        --reference-override pmic.mine.implementation=fused_softplus   # also ours on the paths the speed-ups replace

Prints the settings and the frames/s of each variant, plus three ratios:
``ours(pmic off) / torchrl`` (target >= 1.25), ``ours(pmic on) / torchrl`` (target >= 0.95)
and ``time ratio pmic on / off``; with ``--reference-override`` also the same two ratios for
ours with those overrides (variants ``off-ref`` and ``on-ref``, in the same rotation) and the
paired ratios of each speed-up. Our runs keep glibc's freed memory as the examples do
(``keep_freed_memory=true``; ``--ours-override keep_freed_memory=false`` turns it off);
``--torchrl-keep-freed-memory`` gives TorchRL's script the same through ``GLIBC_TUNABLES``.
The same lines go to ``benchmarks/results/throughput.txt`` (``--out``).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

from reproduction.timing import NotMeasured, measure_variant
from torchrl_pmic.experiments.memory import MMAP_THRESHOLD, TRIM_THRESHOLD

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = Path(__file__).resolve().parent / "torchrl_maddpg.yaml"
EXAMPLE = ROOT / "examples" / "maddpg_pmic.py"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "throughput.txt"
MAX_STEPS, N_AGENTS, HIDDEN, DEPTH = 25, 3, 256, 2
CONFIG_NAME = "maddpg_iddpg"  # the script's @hydra.main(config_name=...)


class BenchmarkError(RuntimeError):
    pass


def torchrl_script() -> Path:
    import torchrl

    path = Path(torchrl.__file__).resolve().parents[1] / "sota-implementations" / "multiagent" / "maddpg_iddpg.py"
    if not path.is_file():
        raise BenchmarkError(f"TorchRL's MADDPG script was not found at {path} (torchrl {torchrl.__version__})")
    return path


def run_subprocess(label: str, cmd: list[str], cwd: Path, env: dict, timeout: float) -> tuple[float, str]:
    """Run ``cmd``; return (wall seconds, stdout + stderr). Raises BenchmarkError on failure."""
    print(f"  [{label}] {shlex.join(cmd)}", flush=True)
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        raise BenchmarkError(f"{label}: timed out after {timeout:.0f} s (--timeout)\n{tail(stderr)}") from None
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise BenchmarkError(
            f"{label}: exited with status {proc.returncode}\n--- last 30 lines of stderr ---\n{tail(proc.stderr)}"
        )
    print(f"  [{label}] {wall:.2f} s", flush=True)
    return wall, proc.stdout + "\n" + proc.stderr


def tail(text: str, n: int = 30) -> str:
    return "\n".join(text.splitlines()[-n:])


def subprocess_env(extra_pythonpath: Path | None, threads: int | None) -> dict:
    env = dict(os.environ)
    env["HYDRA_FULL_ERROR"] = "1"
    env["CUDA_VISIBLE_DEVICES"] = ""  # maddpg_iddpg.py moves to cuda:0 when it sees a GPU; ours runs on device=cpu
    if extra_pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(extra_pythonpath), env.get("PYTHONPATH")) if p)
    if threads is not None:
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env[var] = str(threads)
    return env


def collector_iterations(requested_total: int, actual_batch: int) -> int:
    """Iterations a TorchRL collector runs: it stops once collected frames >= total_frames."""
    return -(-requested_total // actual_batch)


# maddpg_iddpg.py logs "\nIteration <i>" through torchrl's logger, right after batch i is collected
ITERATION_LOG = re.compile(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) \[torchrl\]\[INFO\][^\n]*\nIteration (\d+)")


def log_fps(out: str, batch: int) -> float:
    """frames/s between TorchRL's first and last "Iteration" log lines (ms timestamps), nan if < 2."""
    stamps = [(int(i), datetime.strptime(ts, "%Y-%m-%d %H:%M:%S,%f")) for ts, i in ITERATION_LOG.findall(out)]
    if len(stamps) < 2:
        return math.nan
    (i0, t0), (i1, t1) = stamps[0], stamps[-1]
    seconds = (t1 - t0).total_seconds()
    return (i1 - i0) * batch / seconds if seconds > 0 else math.nan


def run_torchrl(args, s: dict, n_iters: int, workdir: Path) -> tuple[int, float, float]:
    """One run of TorchRL's script with ``n_iters`` iterations; returns (frames, wall seconds, log fps)."""
    from omegaconf import OmegaConf

    script = torchrl_script()
    cfg = OmegaConf.load(TEMPLATE)
    cfg.collector.frames_per_batch = args.frames_per_batch
    cfg.collector.n_iters = n_iters
    cfg.train.num_epochs = args.epochs
    cfg.train.minibatch_size = args.minibatch
    cfg.seed = args.seed
    cfg.model.shared_parameters = args.torchrl_shared_parameters
    confdir = Path(tempfile.mkdtemp(prefix=f"torchrl-{n_iters}it-", dir=workdir))
    OmegaConf.save(cfg, confdir / f"{CONFIG_NAME}.yaml")
    cmd = [
        sys.executable,
        str(script),
        "--config-path",
        str(confdir),
        "--config-name",
        CONFIG_NAME,
        f"hydra.run.dir={confdir / 'run'}",  # keep Hydra's outputs/ out of site-packages
    ]
    env = subprocess_env(script.parent, args.threads)
    if args.torchrl_keep_freed_memory:  # what our examples' keep_freed_memory=true does, through glibc's tunables
        env["GLIBC_TUNABLES"] = (
            f"glibc.malloc.mmap_threshold={MMAP_THRESHOLD}:glibc.malloc.trim_threshold={TRIM_THRESHOLD}"
        )
    wall, out = run_subprocess(f"torchrl {n_iters} it", cmd, script.parent, env, args.timeout)
    seen = [int(i) for i in re.findall(r"Iteration (\d+)", out)]
    expected = collector_iterations(args.frames_per_batch * n_iters, s["actual_batch"])
    if not seen:
        print(f"  warning: torchrl {n_iters} it: no 'Iteration <i>' log lines seen; assuming {expected} iterations")
    elif max(seen) + 1 != expected:
        raise BenchmarkError(f"torchrl {n_iters} it: logged {max(seen) + 1} iterations, expected {expected}")
    return expected * s["actual_batch"], wall, log_fps(out, s["actual_batch"])


def parse_summary(label: str, out: str) -> dict:
    lines = [line for line in out.splitlines() if line.startswith("summary:")]
    if not lines:
        raise BenchmarkError(f"{label}: no line starting with 'summary:' in its output\n{tail(out)}")
    fields = dict(tok.split("=", 1) for tok in lines[-1][len("summary:") :].split() if "=" in tok)
    for key in ("frames", "train_seconds", "fps"):
        if key not in fields:
            raise BenchmarkError(f"{label}: summary line lacks {key}=: {lines[-1]!r}")
    return fields


def run_ours(args, s: dict, n_iters: int, pmic: bool, workdir: Path, extra=()) -> tuple[int, float, float]:
    """One run of examples/maddpg_pmic.py with the ``extra`` overrides last; returns (frames, wall seconds, its
    own summary fps)."""
    rundir = Path(tempfile.mkdtemp(prefix=f"ours-{'pmic' if pmic else 'plain'}-{n_iters}it-", dir=workdir))
    overrides = [
        "env=vmas_simple_spread",
        f"env.num_envs={s['envs']}",
        f"collector.frames_per_batch={s['ours_batch']}",
        f"total_frames={n_iters * s['ours_batch']}",
        f"model.hidden={HIDDEN}",
        "model.activation=tanh",
        f"model.share_actor_params={'true' if args.torchrl_shared_parameters else 'false'}",
        f"train.batch_size={args.minibatch}",
        f"train.replay_size={s['replay_size']}",
        f"train.frames_per_update={s['frames_per_update']}",
        "logger.backend=none",
        "eval.interval_frames=0",
        "checkpoint.enabled=false",
        f"seed={args.seed}",
        f"train.target_actor={'true' if args.target_actor else 'false'}",
        f"pmic.enabled={'true' if pmic else 'false'}",
        f"hydra.run.dir={rundir}",
        "progress=false",  # no tqdm bar
        *args.ours_override,
        *(args.pmic_override if pmic else []),
        *extra,
    ]
    label = f"ours pmic {'on' if pmic else 'off'}{' reference' if extra else ''} {n_iters} it"
    wall, out = run_subprocess(
        label, [sys.executable, str(EXAMPLE), *overrides], ROOT, subprocess_env(None, args.threads), args.timeout
    )
    summary = parse_summary(label, out)
    return int(summary["frames"]), wall, float(summary["fps"])


def settings(args) -> dict:
    if args.frames_per_batch < MAX_STEPS:
        raise BenchmarkError(f"--frames-per-batch must be at least {MAX_STEPS} (one env)")
    if args.frames_per_batch % args.minibatch:
        raise BenchmarkError(
            f"--frames-per-batch ({args.frames_per_batch}) must be a multiple of --minibatch ({args.minibatch}): "
            "TorchRL's maddpg_iddpg.py fails otherwise"
        )
    if not 1 <= args.iters_a < args.iters_b:
        raise BenchmarkError("need 1 <= --iters-a < --iters-b")
    envs = args.frames_per_batch // MAX_STEPS  # what maddpg_iddpg.py computes
    actual_batch = -(-args.frames_per_batch // envs) * envs  # what TorchRL's collector then collects
    steps = args.epochs * (args.frames_per_batch // args.minibatch)  # gradient steps per collector batch
    # Our example wants whole episodes per batch and a frames_per_update that divides the batch.
    ours_batch = envs * MAX_STEPS
    if args.frames_per_update:
        if ours_batch % args.frames_per_update:
            raise BenchmarkError(f"--frames-per-update ({args.frames_per_update}) must divide our batch ({ours_batch})")
        frames_per_update = args.frames_per_update
    else:  # the divisor of our batch whose cadence is closest to TorchRL's (ties: more gradient steps)
        target = steps / actual_batch
        frames_per_update = min(
            (d for d in range(1, ours_batch + 1) if ours_batch % d == 0), key=lambda d: (abs(1 / d - target), d)
        )
    # TorchRL's script sets its buffer to one collector batch; by default ours gets the same size
    replay_size = args.replay_size or args.frames_per_batch
    if replay_size < args.minibatch:
        raise BenchmarkError(f"--replay-size ({replay_size}) must be at least --minibatch ({args.minibatch})")
    return dict(
        envs=envs,
        actual_batch=actual_batch,
        steps=steps,
        ours_batch=ours_batch,
        frames_per_update=frames_per_update,
        replay_size=replay_size,
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n", 1)[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    p.add_argument(
        "--frames-per-batch", type=int, default=5100, help="frames per collector batch requested (envs = this // 25)"
    )
    p.add_argument("--minibatch", type=int, default=1020, help="gradient-step batch size")
    p.add_argument(
        "--epochs",
        type=int,
        default=6,
        help="TorchRL's num_epochs: gradient steps per batch = epochs * (frames_per_batch // minibatch); "
        "the default gives 30 per 5100 frames, one per 170 frames on both sides",
    )
    p.add_argument(
        "--frames-per-update",
        type=int,
        default=None,
        help="our example's train.frames_per_update; must divide our batch (envs * 25). Default: the "
        "divisor whose cadence is closest to TorchRL's",
    )
    p.add_argument(
        "--replay-size",
        type=int,
        default=None,
        help="our train.replay_size. Default: TorchRL's script's buffer, which it sets to "
        "frames_per_batch (one batch); 1000000 is our example's default (a lazy 1e6 storage, "
        "slower to fill and to sample from)",
    )
    p.add_argument("--iters-a", type=int, default=2, help="collector iterations of the short run")
    p.add_argument("--iters-b", type=int, default=10, help="collector iterations of the long run")
    p.add_argument(
        "--retries",
        type=int,
        default=2,
        help="times a variant's pair is run again, its long run twice as long, when the long run took no "
        "longer than the short one (a loaded machine); then the benchmark fails rather than print nan",
    )
    p.add_argument("--repeats", type=int, default=1, help="repeat everything; report medians")
    p.add_argument("--skip-ours", action="store_true", help="only run TorchRL's script")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds allowed per subprocess")
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="set OMP_NUM_THREADS/MKL_NUM_THREADS for every subprocess (default: inherit)",
    )
    p.add_argument(
        "--target-actor",
        type=lambda v: v.lower() in ("1", "true", "yes"),
        default=False,
        metavar="{true,false}",
        help="our train.target_actor. false (default): no target actors, as TorchRL's script "
        "(the same algorithm on both sides); true: MADDPG as published, our example's default",
    )
    p.add_argument(
        "--torchrl-shared-parameters",
        type=lambda v: v.lower() in ("1", "true", "yes"),
        default=True,
        metavar="{true,false}",
        help="TorchRL's model.shared_parameters. true (default): one actor and one centralised critic, "
        "the same FLOPs per step as our per-agent actors and single centralised critic; false: "
        "per-agent actors and three centralised critics (3x the critic work)",
    )
    p.add_argument(
        "--torchrl-keep-freed-memory",
        action="store_true",
        help="give TorchRL's script glibc's malloc thresholds of our examples' keep_freed_memory=true "
        "(GLIBC_TUNABLES); default: its own defaults, as a TorchRL user runs it",
    )
    p.add_argument(
        "--ours-override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a Hydra override for all our runs, e.g. keep_freed_memory=false (repeatable)",
    )
    p.add_argument(
        "--pmic-override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a Hydra override for the PMIC-on runs only, e.g. pmic.estimator_interval=4 (repeatable)",
    )
    p.add_argument(
        "--reference-override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="adds two variants, ours with PMIC off and on with these overrides too (repeatable), e.g. "
        "model.fast_tanh=false pmic.mine.implementation=fused_softplus: a speed-up against the path it replaces, "
        "in one run",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results file")
    args = p.parse_args(argv)

    try:
        s = settings(args)
        if not args.skip_ours and not EXAMPLE.is_file():
            raise BenchmarkError(f"{EXAMPLE} does not exist (use --skip-ours to time TorchRL's script alone)")
        script = torchrl_script()
        import torch
        import torchrl

        header = [
            "Training throughput: TorchRL maddpg_iddpg.py vs examples/maddpg_pmic.py",
            f"torch {torch.__version__}, torchrl {torchrl.__version__}, {os.cpu_count()} CPUs, "
            f"threads {args.threads if args.threads else 'default (' + str(torch.get_num_threads()) + ')'}",
            f"TorchRL script: {script}",
            f"env: VMAS simple_spread, {N_AGENTS} agents, {MAX_STEPS}-step episodes, {s['envs']} envs",
            f"frames per batch: torchrl {s['actual_batch']} ({args.frames_per_batch} requested, rounded up by its "
            f"collector to a multiple of {s['envs']} envs); ours {s['ours_batch']} (whole episodes)",
            f"networks: {HIDDEN}-cell depth-{DEPTH} Tanh MLPs; torchrl "
            + (
                "one shared actor + one centralised critic"
                if args.torchrl_shared_parameters
                else "per-agent actors + per-agent centralised critics"
            )
            + "; ours "
            + ("one shared actor" if args.torchrl_shared_parameters else "per-agent actors")
            + " + one centralised critic; target actors: torchrl none, ours "
            + ("yes (MADDPG as published)" if args.target_actor else "none (train.target_actor=false)"),
            f"minibatch: {args.minibatch}; replay buffer: torchrl {args.frames_per_batch} (its script's "
            f"buffer.memory_size = frames_per_batch), ours {s['replay_size']} (train.replay_size)",
            f"gradient steps per 1000 frames: torchrl {1000 * s['steps'] / s['actual_batch']:.3f} "
            f"({s['steps']} per batch = {args.epochs} epochs x {args.frames_per_batch // args.minibatch}); "
            f"ours {1000 / s['frames_per_update']:.3f} (one per {s['frames_per_update']} frames, "
            f"{s['ours_batch'] // s['frames_per_update']} per batch)",
            "PMIC-on overrides: " + (" ".join(args.pmic_override) or "none (the example's defaults)"),
            "overrides of all our runs: " + (" ".join(args.ours_override) or "none"),
            "reference variants (off-ref, on-ref): "
            + (" ".join(args.reference_override) if args.reference_override else "none"),
            "glibc malloc: ours as its keep_freed_memory option says (default true: freed blocks up to 32 MiB "
            "kept); torchrl "
            + ("the same, through GLIBC_TUNABLES" if args.torchrl_keep_freed_memory else "its defaults"),
            f"timing: fps = (frames_b - frames_a) / (wall_b - wall_a) over whole subprocesses, "
            f"{args.iters_a} vs {args.iters_b} collector iterations, median of {args.repeats} repeat(s)",
        ]
        for line in header:
            print(line)

        variants = ["torchrl"] + ([] if args.skip_ours else ["off", "on"])
        if args.reference_override and not args.skip_ours:
            variants += ["off-ref", "on-ref"]
        fps = {v: [] for v in variants}
        own_fps = {v: [] for v in variants}
        with tempfile.TemporaryDirectory(prefix="pmic-throughput-") as tmp:
            workdir = Path(tmp)
            for r in range(args.repeats):
                print(f"repeat {r + 1}/{args.repeats}", flush=True)
                for v in variants[r % len(variants) :] + variants[: r % len(variants)]:  # rotate the order

                    def run(n: int, v=v) -> tuple[int, float, float]:
                        if v == "torchrl":
                            return run_torchrl(args, s, n, workdir)
                        extra = args.reference_override if v.endswith("-ref") else ()
                        return run_ours(args, s, n, v.startswith("on"), workdir, extra)

                    measured, own_measured = measure_variant(v, run, args.iters_a, args.iters_b, args.retries)
                    fps[v].append(measured)
                    own_fps[v].append(own_measured)
                    print(f"  {v}: {fps[v][-1]:.0f} frames/s", flush=True)
    except (BenchmarkError, NotMeasured) as exc:
        print(f"throughput benchmark FAILED: {exc}", file=sys.stderr)
        return 1

    med = {v: statistics.median(x) for v, x in fps.items()}
    own = {v: statistics.median(x) for v, x in own_fps.items()}
    lines = header + ["frames/s (differenced, start-up excluded):"]
    lines.append(
        f"  torchrl maddpg_iddpg.py   {med['torchrl']:9.0f}   (from its Iteration-log timestamps: {own['torchrl']:.0f})"
    )
    if args.skip_ours:
        lines.append("  ours (pmic off/on)        skipped (--skip-ours)")
    else:
        lines.append(f"  ours (pmic off)           {med['off']:9.0f}   (its own summary fps: {own['off']:.0f})")
        lines.append(f"  ours (pmic on)            {med['on']:9.0f}   (its own summary fps: {own['on']:.0f})")
        lines.append(f"ours(pmic off) / torchrl:   {med['off'] / med['torchrl']:.3f}x   (target >= 1.25)")
        lines.append(f"ours(pmic on) / torchrl:    {med['on'] / med['torchrl']:.3f}x   (target >= 0.95)")
        lines.append(f"time ratio pmic on / off:   {med['off'] / med['on']:.3f}x")
        if "off-ref" in med:
            for v in ("off-ref", "on-ref"):
                lines.append(f"  ours ({v})             {med[v]:9.0f}   (its own summary fps: {own[v]:.0f})")
            lines.append(
                f"reference: ours(pmic off) / torchrl {med['off-ref'] / med['torchrl']:.3f}x, "
                f"ours(pmic on) / torchrl {med['on-ref'] / med['torchrl']:.3f}x"
            )
    if args.repeats > 1:
        for v, x in fps.items():
            lines.append(f"  all repeats, {v}: " + ", ".join(f"{f:.0f}" for f in x))
        if not args.skip_ours:  # ratios within a repeat: the machine's drift between repeats cancels
            pairs = [
                ("off / torchrl", "off", "torchrl"),
                ("on / torchrl", "on", "torchrl"),
                ("time on / off", "off", "on"),
            ]
            if "off-ref" in fps:
                pairs += [
                    ("off-ref / torchrl", "off-ref", "torchrl"),
                    ("on-ref / torchrl", "on-ref", "torchrl"),
                    ("off / off-ref", "off", "off-ref"),
                    ("on / on-ref", "on", "on-ref"),
                ]
            for label, num, den in pairs:
                paired = [a / b for a, b in zip(fps[num], fps[den])]
                lines.append(
                    f"  paired ratios, {label}: "
                    + ", ".join(f"{x:.3f}" for x in paired)
                    + f"  (median {statistics.median(paired):.3f})"
                )
    print()
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
