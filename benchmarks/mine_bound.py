"""MINE's all-pairs JSD step at the paper's batch: where its time goes, eager and with torch.compile.

    python benchmarks/mine_bound.py                 # B = 1024, predator-prey 3's sizes, 2 threads
    python benchmarks/mine_bound.py --batch 256 --threads 1

Times one MINE training step on a batch (critic terms, the bound with every other sample
a marginal sample, backward) and its parts: the encoders and the ``[B, B]`` critic matrix
(``critic_terms``), the bound's forward (softplus over the matrix and the row means), and
the backward. The variants alternate in rounds (median over rounds), and the compiled
bound (``torch.compile(jsd_per_sample)``, inductor's fused CPU kernels) is checked against
the eager one first.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from torchrl_pmic.estimators import MINE, jsd_per_sample


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--state-dim", type=int, default=54, help="joint state (predator-prey 3: 3 x 18)")
    parser.add_argument("--action-dim", type=int, default=6, help="joint action (predator-prey 3: 3 x 2)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=20, help="steps per variant and round")
    args = parser.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(args.threads)
    mine = MINE(args.state_dim, args.action_dim)
    state, action = torch.randn(args.batch, args.state_dim), torch.randn(args.batch, args.action_dim)
    compiled = torch.compile(jsd_per_sample, dynamic=False)

    def step(bound, parts=None):
        clock = time.perf_counter()
        joint, marginal = mine.critic_terms(state, action)
        terms = time.perf_counter()
        loss = -bound(joint, marginal, exclude_diagonal=True).mean()
        forward = time.perf_counter()
        loss.backward()
        mine.zero_grad(set_to_none=True)
        if parts is not None:
            parts["critic terms"].append(terms - clock)
            parts["bound forward"].append(forward - terms)
            parts["backward"].append(time.perf_counter() - forward)

    start = time.perf_counter()
    with torch.no_grad():
        joint, marginal = mine.critic_terms(state, action)
        eager = jsd_per_sample(joint, marginal, exclude_diagonal=True)
        difference = float((compiled(joint, marginal, exclude_diagonal=True) - eager).abs().max())
    print(
        f"torch.compile of the bound: {time.perf_counter() - start:.1f} s; largest difference to eager {difference:.2e}"
    )
    variants = {"eager": jsd_per_sample, "compiled bound": compiled}
    for bound in variants.values():  # warm-up
        for _ in range(3):
            step(bound)
    parts = {name: {"critic terms": [], "bound forward": [], "backward": []} for name in variants}
    for _ in range(args.rounds):
        for name, bound in variants.items():
            for _ in range(args.steps):
                step(bound, parts[name])
    print(
        f"MINE step, B={args.batch}, state {args.state_dim}, action {args.action_dim}, {args.threads} threads, "
        f"median ms over {args.rounds} rounds of {args.steps} steps"
    )
    print(f"    {'variant':<16}" + "".join(f"{part:>15}" for part in next(iter(parts.values()))) + f"{'total':>10}")
    for name, timings in parts.items():
        medians = {part: 1e3 * statistics.median(values) for part, values in timings.items()}
        print(
            f"    {name:<16}"
            + "".join(f"{value:>15.2f}" for value in medians.values())
            + f"{sum(medians.values()):>10.2f}"
        )


if __name__ == "__main__":
    main()
