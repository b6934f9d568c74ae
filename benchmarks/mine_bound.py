"""MINE's all-pairs JSD step at the paper's batch: the plain, compiled and fused paths side by side.

    python benchmarks/mine_bound.py                 # B = 1024, predator-prey 3's sizes, 2 threads
    python benchmarks/mine_bound.py --batch 256 --threads 1

Times, per variant, one MINE training step on a batch (the forward to the per-sample bound
with every other sample a marginal sample, its mean, the backward) and the bonus' forward
(the same bound under ``torch.inference_mode``, as the reward transform computes it):

* ``plain``: ``MINE(implementation="tensor")``, tensor operations on the ``[B, B]`` critic matrix;
* ``plain, compiled bound``: the same with ``torch.compile(jsd_per_sample)`` (inductor's
  fused CPU kernels), checked against the eager bound first;
* ``fused, softplus``: ``MINE(implementation="fused_softplus")``, one autograd node over all pairs;
* ``fused, sigmoid_products``: ``MINE()`` (``implementation="fused"``), the package default
  (``torchrl_pmic.all_pairs``).

The four share their weights; the variants alternate in rounds (median over rounds), and
the largest difference of each one's bound to the plain one's is printed.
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
    mines = {
        "plain": MINE(args.state_dim, args.action_dim, implementation="tensor"),
        "fused, softplus": MINE(args.state_dim, args.action_dim, implementation="fused_softplus"),
        "fused, sigmoid_products": MINE(args.state_dim, args.action_dim, implementation="fused"),
    }
    for mine in mines.values():
        mine.load_state_dict(mines["plain"].state_dict())
    state, action = torch.randn(args.batch, args.state_dim), torch.randn(args.batch, args.action_dim)
    compiled = torch.compile(jsd_per_sample, dynamic=False)

    def compiled_bound(state, action):
        joint, marginal = mines["plain"].critic_terms(state, action)
        return compiled(joint, marginal, exclude_diagonal=True)

    variants = {
        "plain": mines["plain"],
        "plain, compiled bound": compiled_bound,
        "fused, softplus": mines["fused, softplus"],
        "fused, sigmoid_products": mines["fused, sigmoid_products"],
    }
    start = time.perf_counter()
    with torch.no_grad():
        reference = mines["plain"](state, action)
        difference = {name: float((bound(state, action) - reference).abs().max()) for name, bound in variants.items()}
    print(f"torch.compile of the bound and the first calls: {time.perf_counter() - start:.1f} s")

    def step(bound, parts=None):
        clock = time.perf_counter()
        loss = -bound(state, action).mean()
        forward = time.perf_counter()
        loss.backward()
        for mine in mines.values():
            mine.zero_grad(set_to_none=True)
        backward = time.perf_counter()
        with torch.inference_mode():
            bound(state, action)
        if parts is not None:
            parts["step forward"].append(forward - clock)
            parts["step backward"].append(backward - forward)
            parts["bonus forward"].append(time.perf_counter() - backward)

    for bound in variants.values():  # warm-up
        for _ in range(3):
            step(bound)
    parts = {name: {"step forward": [], "step backward": [], "bonus forward": []} for name in variants}
    for _ in range(args.rounds):
        for name, bound in variants.items():
            for _ in range(args.steps):
                step(bound, parts[name])
    print(
        f"MINE step and bonus, B={args.batch}, state {args.state_dim}, action {args.action_dim}, "
        f"{args.threads} threads, median ms over {args.rounds} rounds of {args.steps} steps"
    )
    print(
        f"    {'variant':<25}"
        + "".join(f"{part:>15}" for part in next(iter(parts.values())))
        + f"{'step':>9}{'total':>9}{'max |diff| to plain':>22}"
    )
    for name, timings in parts.items():
        medians = {part: 1e3 * statistics.median(values) for part, values in timings.items()}
        step_ms = medians["step forward"] + medians["step backward"]
        print(
            f"    {name:<25}"
            + "".join(f"{value:>15.2f}" for value in medians.values())
            + f"{step_ms:>9.2f}{sum(medians.values()):>9.2f}{difference[name]:>22.2e}"
        )


if __name__ == "__main__":
    main()
