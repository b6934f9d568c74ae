"""What PMIC costs on top of MADDPG, measured side by side in one process.

Both variants run VMAS simple_spread (3 agents, 25-step episodes) with the MADDPG
of ``examples/maddpg_pmic.py`` (its ``make_maddpg``: 64-64 actors, a centralised
64-64 critic, DDPGLoss with target networks, TD0, SoftUpdate) and the authors'
cadence: one update at batch 1024 per 100 environment frames. PMIC adds DualProgressiveReplayBuffer (routing), one MINE
step on D+ and one CLUB step on D- per update (k = 1), and PMICRewardTransform on
each sampled batch. The variants alternate chunk by chunk so that machine drift
hits both alike.

    python benchmarks/overhead.py                 # the default: 40k timed frames each
    python benchmarks/overhead.py --frames 8000   # a quick look

Prints (a) the time per 1000 frames of each variant and their ratio (the paper's
table has 30.96 s / 24.43 s = 1.27x), (b) the per-update breakdown, and (c) PMIC-QMIX
over QMIX and PMIC-MASAC over MASAC: ``examples/qmix_pmic.py`` and
``examples/masac_pmic.py`` run with PMIC on and off (alternating, ``--repeats`` each; no
evaluation, no checkpoints, no logger), timed by their own training clock.

    python benchmarks/overhead.py --examples          # skip (c)
    python benchmarks/overhead.py --example-frames 128000
"""

from __future__ import annotations

import argparse
import statistics
from functools import partial

import torch
from omegaconf import OmegaConf

from reproduction.timing import (
    BATCH,
    EXAMPLE_PMIC,
    FRAMES_PER_UPDATE,
    N_AGENTS,
    Variant,
    example_seconds,
    time_alternating,
    warm_up,
)
from torchrl_pmic.experiments.memory import keep_freed_memory


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=40_000, help="timed frames per variant")
    parser.add_argument(
        "--env",
        default="vmas_simple_spread",
        choices=["vmas_simple_spread", "predator_prey", "cooperative_navigation"],
        help="the VMAS task (3 agents, 25-step episodes); predator_prey is the authors' comparison's",
    )
    parser.add_argument(
        "--num-envs",
        type=int,
        default=128,
        help="vectorised VMAS envs (the example's default; a batch is 25 steps of each)",
    )
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the model node for every variant, e.g. hidden=256 or activation=tanh (repeatable); "
        "with activation=tanh a 'maddpg-nn-tanh' variant (fast_tanh=false) runs beside",
    )
    parser.add_argument("--chunks", type=int, default=10, help="alternations between the variants")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--malloc-defaults",
        action="store_true",
        help="leave glibc's malloc thresholds as they are (the examples' keep_freed_memory=false)",
    )
    parser.add_argument(
        "--fast-marginals",
        type=int,
        default=64,
        help="MINE marginal samples per joint sample in the 'pmic-fast' variant",
    )
    parser.add_argument(
        "--examples",
        nargs="*",
        default=["qmix", "masac"],
        choices=["qmix", "masac"],
        help="(c): the examples to time with PMIC on and off (none: skip)",
    )
    parser.add_argument("--example-frames", type=int, default=64_000, help="(c): frames per example run")
    parser.add_argument("--repeats", type=int, default=2, help="(c): runs per example and setting")
    args = parser.parse_args()
    kept = keep_freed_memory(not args.malloc_defaults)  # as the examples do (keep_freed_memory=true)
    if args.threads:
        torch.set_num_threads(args.threads)

    # every variant on the same env, envs, seed and model options; only the PMIC options differ
    variant = partial(Variant, num_envs=args.num_envs, seed=args.seed, env_name=args.env, model=args.model)
    variants = {
        "maddpg": variant(None),
        # the plugin's defaults: every other sample of the batch is a marginal sample, D+/D- keep everything
        "pmic": variant({"marginals": None, "estimator_keys": False}),
        # what examples/maddpg_pmic.py runs by default: the same marginals, D+/D- keep the state and action
        # and its estimator step (PMIC.estimator_step: one DualMILoss call, one fused Adam step)
        "pmic-example": variant(EXAMPLE_PMIC),
        # the same with the fused forward's torch softplus (pmic.mine.implementation=fused_softplus)
        "pmic-softplus": variant({**EXAMPLE_PMIC, "implementation": "fused_softplus"}),
        # the same with MINE's plain tensor path (pmic.mine.implementation=tensor), as before the fused bound
        "pmic-unfused": variant({**EXAMPLE_PMIC, "implementation": "tensor"}),
        "pmic-fast": variant({"marginals": args.fast_marginals, "estimator_keys": True}),
    }
    if OmegaConf.from_dotlist(args.model).get("activation") == "tanh":  # the tanh networks with torch.nn.Tanh too
        variants["maddpg-nn-tanh"] = variant(None, model=[*args.model, "fast_tanh=false"])
    warm_up(variants.values())
    timers, frames, elapsed = time_alternating(variants, args.chunks, args.frames)
    for variant in variants.values():
        variant.close()

    per_1000 = {name: 1000 * elapsed[name] / frames[name] for name in variants}
    print(
        f"{args.env}, {N_AGENTS} agents, {args.num_envs} envs, one update at batch {BATCH} per "
        f"{FRAMES_PER_UPDATE} frames, {frames['maddpg']} timed frames per variant, torch threads "
        f"{torch.get_num_threads()}"
        f", glibc malloc keeps freed blocks: {'yes' if kept else 'no'}"
    )
    print("pmic: the plugin's defaults (MINE marginals = every other sample, D+/D- keep every entry)")
    print(
        "pmic-example: examples/maddpg_pmic.py's defaults (the same marginals, D+/D- keep the state and action) "
        "and its estimator step (one DualMILoss call, one fused Adam step)"
    )
    print(
        "pmic-softplus: pmic-example with pmic.mine.implementation=fused_softplus "
        "(the fused forward's softplus over [B, B])"
    )
    print(
        "pmic-unfused: pmic-example with pmic.mine.implementation=tensor (MINE's bound through plain tensor operations)"
    )
    print(f"pmic-fast: MINE marginals={args.fast_marginals}, D+/D- keep only the state and action entries")
    print("model options of every variant: " + (" ".join(args.model) or "the config's defaults"))
    if "maddpg-nn-tanh" in variants:
        print("maddpg-nn-tanh: maddpg with model.fast_tanh=false (torch.nn.Tanh)")
    print("(a) seconds per 1000 frames")
    for name in variants:
        ratio = per_1000[name] / per_1000["maddpg"]
        print(
            f"    {name:<12} {per_1000[name]:.3f} s   ({frames[name] / elapsed[name]:6.0f} frames/s)"
            f"   {ratio:.3f}x maddpg"
        )
    print("    (paper, HalfCheetah 6x1: 30.96 s / 24.43 s = 1.27x; target <= 1.10x)")
    print("(b) per update (ms), mean over the timed run")
    rows = sorted({row for timer in timers.values() for row in timer.seconds})
    print(f"    {'section':<28}" + "".join(f"{name:>14}" for name in variants))
    for row in rows:
        cells = []
        for name in variants:
            updates = timers[name].counts["maddpg update"]
            seconds = timers[name].seconds.get(row)
            cells.append(f"{1000 * seconds / updates:14.2f}" if seconds is not None else f"{'-':>14}")
        print(f"    {row:<28}" + "".join(cells))
    base = timers["maddpg"]
    for name in ("pmic", "pmic-example", "pmic-softplus", "pmic-unfused", "pmic-fast"):
        timer, updates = timers[name], timers[name].counts["maddpg update"]
        routing = (
            timer.seconds["extend (pmic: + routing)"] - base.seconds["extend"] * updates / base.counts["maddpg update"]
        )
        transform = (
            timer.seconds["sample (pmic: + transform)"]
            - base.seconds["sample"] * updates / base.counts["maddpg update"]
        )
        print(
            f"    {name}: routing (its extend - plain extend) {1000 * routing / updates:.2f} ms, "
            f"transform (its sample - plain sample) {1000 * transform / updates:.2f} ms per update"
        )
    if args.examples:
        time_examples(args.examples, args.example_frames, args.repeats, args.seed)


def time_examples(examples: list[str], frames: int, repeats: int, seed: int) -> None:
    print(
        f"(c) the QMIX and MASAC examples, VMAS simple_spread, their defaults (one update at batch 1024 per "
        f"100 frames), {frames} frames per run, {repeats} runs each (alternating), median seconds per 1000 frames"
    )
    for example in examples:
        seconds = {True: [], False: []}
        for _ in range(repeats):
            for pmic in (False, True):
                seconds[pmic].append(example_seconds(example, pmic, frames, seed))
        per_1000 = {pmic: 1000 * statistics.median(values) / frames for pmic, values in seconds.items()}
        name = example.upper()
        print(
            f"    {name:<6} {per_1000[False]:.3f} s   PMIC-{name} {per_1000[True]:.3f} s   "
            f"{per_1000[True] / per_1000[False]:.3f}x   (target <= 1.10x)"
        )


if __name__ == "__main__":
    main()
