"""The floors under PMIC's speed targets on this machine, measured in one process.

The targets are ratios of whole training runs. What bounds each of them from below, without
changing what a run computes, is measured here:

(a) MINE's all-pairs arithmetic at the paper's batch (1024, 64-unit embeddings): the matrix
    products an exact all-pairs bound cannot do without (the step's ``T = E_s E_u^T`` and
    its two gradient products ``dT @ E_u``, ``dT^T @ E_s``; the bonus' ``T``) and one
    elementwise pass (a sigmoid) over each ``[B, B]`` matrix, beside a 2048^3 product for
    the rate this CPU attains, and the package's fused path (``torchrl_pmic.all_pairs``) on
    the same embeddings.
(b) Predator-Prey 3 at the authors' cadence (one update at batch 1024 per 100 frames), plain
    MADDPG and PMIC-MADDPG as ``examples/maddpg_pmic.py`` runs them (``overhead.py``'s
    ``maddpg`` and ``pmic-example`` variants, from :mod:`reproduction.timing`,
    alternating): plain MADDPG's cycle per update, PMIC's part of the cycle (the difference
    of the two cycles) and the ratios of issue 33's targets 1 (PMIC's part at most 2.0x
    (a)'s floor) and 3 (PMIC-MADDPG at most 1.50x MADDPG), with what target 3's ratio would
    be were PMIC's part only (a)'s floor, or only the package's all-pairs terms. The
    retired 10x-the-authors' ratio (600 frames/s) is reported, not aimed at.
(c) The share of MADDPG's update (TorchRL's ``DDPGLoss`` as ``examples/maddpg_pmic.py`` builds it) spent
    in matrix products, by the torch profiler, on (b)'s workload and on ``throughput.py``'s
    (VMAS simple_spread, 204 envs, 256-cell Tanh networks, one shared actor, one update at
    batch 1020 per 170 frames), with the cycle there and VMAS's own cost (random actions, no
    policy). TorchRL's script runs the same stock loss on the same networks and the same
    VMAS, so were everything else free, ours with PMIC off would be at most
    ``cycle / (update + VMAS)`` times faster than it is now against TorchRL's script, and
    with PMIC on at most ``cycle_on / (update + VMAS + (a)'s floor)``: ``throughput.py``'s
    ratios times these are the ceilings of target 2 (against TorchRL's script: PMIC off at
    least 1.25x, PMIC on at least 0.95x).

    python benchmarks/floors.py                  # about a minute on a 2-core CPU
    python benchmarks/floors.py --frames 8000    # a quick look
    python benchmarks/floors.py --compile        # (b) also with pmic.compile=true
    python benchmarks/floors.py --rounds 5       # (a) and (b) five times: targets 1 and 3 as medians of 5
"""

from __future__ import annotations

import argparse
import statistics
import time
from functools import partial

import torch
from torch.profiler import profile

from reproduction.timing import BATCH, EXAMPLE_PMIC, MAX_STEPS, Variant, time_alternating, warm_up
from torchrl_pmic.all_pairs import jsd_all_pairs
from torchrl_pmic.experiments.memory import keep_freed_memory

#: the authors' PMIC on Predator-Prey 3 here: 1.67 s per 1000 frames (REFERENCE-NOTES.md); 10x that was a retired target
AUTHORS_FRAMES_PER_SECOND = 600
#: aten operators that are matrix products (their self time is the products' kernels)
MATRIX_PRODUCTS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm", "aten::addbmm", "aten::addmv", "aten::mv")
#: benchmarks/throughput.py's default workload, on our side
THROUGHPUT_WORKLOAD = {
    "env_name": "vmas_simple_spread",
    "num_envs": 204,
    "model": ["hidden=256", "activation=tanh", "share_actor_params=true"],
    "batch_size": 1020,
    "frames_per_update": 170,
}


def median_ms(fn, repeats: int, warmup: int = 10) -> float:
    """The median wall-clock milliseconds of ``fn()`` over ``repeats`` calls, after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        seconds.append(time.perf_counter() - start)
    return 1000 * statistics.median(seconds)


def gflops(milliseconds: float, m: int, k: int, n: int) -> float:
    return 2 * m * k * n / milliseconds / 1e6


def all_pairs_floor(batch: int, dim: int, repeats: int) -> dict[str, float]:
    """(a): the unavoidable all-pairs arithmetic and the package's fused path, in ms."""
    embed_s, embed_u = torch.randn(batch, dim) / dim**0.5, torch.randn(batch, dim)
    scores, grad = torch.empty(batch, batch), torch.randn(batch, batch)
    times = {
        "product": median_ms(lambda: torch.mm(embed_s, embed_u.T, out=scores), repeats),
        "grad_state": median_ms(lambda: grad @ embed_u, repeats),
        "grad_action": median_ms(lambda: grad.T @ embed_s, repeats),
        "sigmoid": median_ms(lambda: torch.sigmoid(grad, out=scores), repeats),
    }
    big = torch.randn(2048, 2048)
    times["big"] = median_ms(lambda: big @ big, max(5, repeats // 20), warmup=2)
    times["floor_step"] = times["product"] + times["grad_state"] + times["grad_action"] + times["sigmoid"]
    times["floor_bonus"] = times["product"] + times["sigmoid"]

    state, action = embed_s.clone().requires_grad_(), embed_u.clone().requires_grad_()

    def package_step():
        jsd_all_pairs(state, action).mean().backward()
        state.grad = action.grad = None

    def package_bonus():
        with torch.inference_mode():
            jsd_all_pairs(embed_s, embed_u)

    times["package_step"] = median_ms(package_step, repeats)
    times["package_bonus"] = median_ms(package_bonus, repeats)
    return times


def cycles(variants: dict, chunks: int, frames: int) -> dict[str, dict[str, float]]:
    """(b): each variant's wall-clock ms per update and its sections', variants alternating."""
    warm_up(variants.values())
    timers, _, elapsed = time_alternating(variants, chunks, frames)
    out = {}
    for name, timer in timers.items():
        updates = timer.counts["maddpg update"]
        out[name] = {section: 1000 * seconds / updates for section, seconds in timer.seconds.items()}
        out[name]["cycle"] = 1000 * elapsed[name] / updates
    return out


def matrix_product_share(variant: Variant, updates: int) -> tuple[float, float]:
    """(c): ms per MADDPG update, and the ms of it in matrix-product kernels (torch profiler)."""
    batch = variant.rb.sample()
    wall = median_ms(lambda: variant.update(batch), updates, warmup=5)
    with profile() as prof:
        for _ in range(updates):
            variant.update(batch)
    products = sum(event.self_cpu_time_total for event in prof.key_averages() if event.key in MATRIX_PRODUCTS)
    return wall, products / 1000 / updates


def env_step_ms(variant: Variant, frames: int) -> float:
    """VMAS's own cost (random actions, no policy, no collector) in ms per ``frames`` frames."""
    env, repeats = variant.env, 5
    frames_per_rollout = env.batch_size.numel() * MAX_STEPS
    rollout_ms = median_ms(lambda: env.rollout(MAX_STEPS, break_when_any_done=False), repeats, warmup=1)
    return rollout_ms * frames / frames_per_rollout


def floor_ms(a: dict[str, float]) -> float:
    """(a)'s floor per update: the step's all-pairs arithmetic and the bonus'."""
    return a["floor_step"] + a["floor_bonus"]


def report_a_b(a: dict[str, float], b: dict[str, dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Prints (a) and (b); returns, per PMIC variant of ``b``, its part over (a)'s floor and its
    cycle over plain MADDPG's (targets 1 and 3)."""
    print(f"(a) MINE's all-pairs arithmetic at batch {BATCH}, 64-unit embeddings, median ms")
    print(
        f"    T = E_s E_u^T {a['product']:.2f} ({gflops(a['product'], BATCH, 64, BATCH):.0f} GFLOP/s), "
        f"dT @ E_u {a['grad_state']:.2f}, dT^T @ E_s {a['grad_action']:.2f}, "
        f"one sigmoid over [B, B] {a['sigmoid']:.2f}; a 2048^3 product runs at "
        f"{gflops(a['big'], 2048, 2048, 2048):.0f} GFLOP/s"
    )
    floor = floor_ms(a)
    package = a["package_step"] + a["package_bonus"]
    print(
        f"    floor: the step {a['floor_step']:.2f} (3 products, 1 pass) + the bonus {a['floor_bonus']:.2f} "
        f"(1 product, 1 pass) = {floor:.2f} ms per update"
    )
    print(
        f"    the package (jsd_all_pairs, fused, sigmoid_products): the step {a['package_step']:.2f} + the bonus "
        f"{a['package_bonus']:.2f} = {package:.2f} ms"
    )
    plain, pmic = b["maddpg"]["cycle"], b["pmic"]["cycle"]
    print("(b) Predator-Prey 3, 128 envs, one update at batch 1024 per 100 frames, ms per update")
    for name, sections in b.items():
        print(f"    {name:<7} " + ", ".join(f"{section} {ms:.2f}" for section, ms in sections.items()))
    figures = {}
    for name in b:
        if name == "maddpg":
            continue
        part = b[name]["cycle"] - plain
        figures[name] = (part / floor, b[name]["cycle"] / plain)
        print(
            f"    {name}: PMIC's part {part:.2f} ms, {part / floor:.2f}x (a)'s floor (target 1: at most 2.0x); "
            f"PMIC-MADDPG / MADDPG {b[name]['cycle'] / plain:.3f}x (target 3: at most 1.50x)"
        )
    print(
        f"    were PMIC's part the package's all-pairs terms alone, PMIC-MADDPG / MADDPG would be "
        f"{(plain + package) / plain:.3f}x; (a)'s floor alone {(plain + floor) / plain:.3f}x"
    )
    budget = 100 * 1000 / (10 * AUTHORS_FRAMES_PER_SECOND)
    print(
        f"    10x the authors' {AUTHORS_FRAMES_PER_SECOND} frames/s (retired, reported) allows {budget:.1f} ms per 100 "
        f"frames: plain MADDPG takes {plain:.2f}, plain MADDPG + (a)'s floor {plain + floor:.2f}, "
        f"PMIC-MADDPG {pmic:.2f}"
    )
    return figures


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=32_000, help="timed frames per variant in (b)")
    parser.add_argument("--chunks", type=int, default=8, help="alternations between the variants in (b) and (c)")
    parser.add_argument("--repeats", type=int, default=200, help="calls per median in (a)")
    parser.add_argument("--updates", type=int, default=30, help="MADDPG updates timed and profiled in (c)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--rounds", type=int, default=1, help="(a) and (b) this many times over; targets 1 and 3 as medians"
    )
    parser.add_argument(
        "--compile", action="store_true", help="(b): also PMIC-MADDPG with pmic.compile=true ('pmic-compile')"
    )
    args = parser.parse_args()
    keep_freed_memory()  # as the examples do
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")

    pp3 = partial(Variant, num_envs=128, seed=args.seed, env_name="predator_prey")
    spread = partial(Variant, seed=args.seed, **THROUGHPUT_WORKLOAD)
    variants = {"maddpg": pp3(None), "pmic": pp3(EXAMPLE_PMIC)}
    if args.compile:
        variants["pmic-compile"] = pp3({**EXAMPLE_PMIC, "compile": True})
    rounds = []  # per round, per PMIC variant: (part / floor, PMIC-MADDPG / MADDPG)
    for round_ in range(args.rounds):
        if args.rounds > 1:
            print(f"round {round_ + 1} of {args.rounds}", flush=True)
        a = all_pairs_floor(BATCH, 64, args.repeats)
        rounds.append(report_a_b(a, cycles(variants, args.chunks, args.frames)))
    if args.rounds > 1:
        print(f"targets 1 and 3, medians over {args.rounds} rounds (each round's figure in brackets)")
        for name in rounds[0]:
            cells = []
            for i, figure in enumerate(("part / floor", "PMIC-MADDPG / MADDPG")):
                values = [figures[name][i] for figures in rounds]
                each = ", ".join(f"{v:.3f}" for v in values)
                cells.append(f"{figure} {statistics.median(values):.3f} ({each})")
            print(f"    {name}: " + "; ".join(cells) + " (target 1: at most 2.0x; target 3: at most 1.50x)")
    floor = floor_ms(a)  # the last round's, for (c)

    print(
        "(c) MADDPG's update (TorchRL's DDPGLoss, both Adam steps, the target update) on a fixed batch: "
        "ms, and the ms of it in matrix-product kernels"
    )
    for name, variant in variants.items():
        wall, products = matrix_product_share(variant, args.updates)
        print(f"    Predator-Prey 3, {name:<7} {wall:.2f} ms, products {products:.2f} ({products / wall:.0%})")
        variant.close()
    variants = {"maddpg": spread(None), "pmic": spread(EXAMPLE_PMIC)}
    c = cycles(variants, args.chunks, args.chunks * variants["maddpg"].frames_per_batch)  # one batch per chunk
    wall, products = matrix_product_share(variants["maddpg"], args.updates)
    env_ms = env_step_ms(variants["maddpg"], THROUGHPUT_WORKLOAD["frames_per_update"])
    for variant in variants.values():
        variant.close()
    off, on = c["maddpg"]["cycle"], c["pmic"]["cycle"]
    step = c["maddpg"]["maddpg update"]
    print(
        f"    throughput.py's workload, maddpg {wall:.2f} ms, products {products:.2f} ({products / wall:.0%}); "
        f"in the cycle: the update {step:.2f} of {off:.2f} ms per 170 frames, PMIC-MADDPG {on:.2f}; "
        f"VMAS itself (random actions, no policy) {env_ms:.2f} ms per 170 frames"
    )
    print(
        f"    were everything but the update and VMAS's own steps free, ours would be {off / (step + env_ms):.3f}x "
        f"faster with PMIC off than in this run, and {on / (step + env_ms + floor):.3f}x with PMIC on and PMIC at "
        "(a)'s floor: throughput.py's ratios times these are target 2's ceilings"
    )


if __name__ == "__main__":
    main()
