"""Random-action speed of every environment in ``torchrl_pmic.envs``, through TorchRL.

    python benchmarks/env_speed.py                   # every env, 64 vectorised VMAS envs
    python benchmarks/env_speed.py --num-envs 1024 --envs wildlife_rescue

VMAS scenarios run ``--num-envs`` environments in one batched process (frames/s counts
env steps, summed over the batch); MA-MuJoCo and PettingZoo step one env per call
(``num_envs=1``). Each figure is the median of ``--repeats`` timed rollouts after one
untimed warm-up rollout. Run it alone: another PyTorch process on a 2-core machine slows
both down many times over.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from torchrl_pmic.envs import ENVS, make_env

VMAS = {
    "vmas_simple_spread": {},
    "cooperative_navigation": {},
    "predator_prey": {},
    "predator_prey_24": {"n_agents": 24},
    "wildlife_rescue": {"n_agents": 2},
    "wildlife_rescue_discrete": {"n_agents": 2, "continuous_actions": False},
}
SINGLE = {"halfcheetah_2x3": {}, "halfcheetah_6x1": {}, "mpe2_simple_spread": {}}


def frames_per_second(name: str, kwargs: dict, num_envs: int, steps: int, repeats: int) -> float:
    registered = {"predator_prey_24": "predator_prey", "wildlife_rescue_discrete": "wildlife_rescue"}.get(name, name)
    env = make_env(registered, num_envs=num_envs, seed=0, **kwargs)
    env.rollout(steps, break_when_any_done=False)  # warm-up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        env.rollout(steps, break_when_any_done=False)
        rates.append(num_envs * steps / (time.perf_counter() - start))
    env.close()
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=64, help="vectorised VMAS envs")
    parser.add_argument("--steps", type=int, default=300, help="steps per timed rollout")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--envs", nargs="*", default=None, help="a subset of the names below")
    args = parser.parse_args()
    names = args.envs or [*VMAS, *SINGLE]
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; "
        f"VMAS at {args.num_envs} envs, others at 1 env; median of {args.repeats}"
    )
    print(f"{'env':28s} {'envs':>5s} {'frames/s':>10s}")
    for name in names:
        if name not in VMAS and name not in SINGLE:
            raise SystemExit(f"--envs: unknown {name!r}; known: {[*VMAS, *SINGLE]} (registered: {sorted(ENVS)})")
        num_envs = args.num_envs if name in VMAS else 1
        kwargs = VMAS.get(name, SINGLE.get(name))
        steps = args.steps if name in VMAS else 10 * args.steps
        print(
            f"{name:28s} {num_envs:5d} {frames_per_second(name, kwargs, num_envs, steps, args.repeats):10.0f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
