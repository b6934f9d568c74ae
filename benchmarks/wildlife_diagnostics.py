"""Why MADDPG does or does not learn Wildlife Rescue: what its exploration ever meets.

    python benchmarks/wildlife_diagnostics.py --out benchmarks/results/wildlife_rescue/diagnostics.md
    python benchmarks/wildlife_diagnostics.py exploration.noise=gaussian +env.kwargs.catch_radius=0.16

Three measurements on the scenario as configured (``conf/env/wildlife_rescue.yaml`` plus the
overrides given, the Hydra overrides of ``examples/maddpg_pmic.py``):

1. **Reachability.** Both agents head at full force for their scripted targets (tiger/tiger,
   deer/deer, cat/cat, deer/cat): the fraction of episodes that end in that joint behaviour,
   the step of each agent's catch, and the team reward paid.
2. **What exploration meets.** The policies that fill the replay at the start of training:
   uniform random actions, and a freshly initialised MADDPG actor with the run's exploration
   noise at its initial scale (one per seed). Per policy: each agent's outcomes (tiger, deer,
   cat, nothing), the joint behaviours, how often an episode pays more than 0, less than 0 or
   nothing, and how close each agent ever came to each animal.
3. **What the critic sees.** The same episodes as transitions: the fraction of the replay's
   rewards that are not zero, and the mean of the positive and the negative ones.

Each figure is printed with the number of episodes it is measured on.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from reproduction.timing import example
from torchrl_pmic.envs.wildlife_rescue import ANIMALS, NOTHING, OUTCOMES, joint_behaviour
from torchrl_pmic.envs.wildlife_rescue import BEHAVIOURS as JOINT
from torchrl_pmic.experiments.config import check_config, register_configs
from torchrl_pmic.experiments.environments import make_envs

ROOT = Path(__file__).resolve().parents[1]
#: scripted joint behaviours: (agent 0's target, agent 1's target), 0 tiger, 1 deer, 2 cat
SCRIPTED = {"tiger/tiger": (0, 0), "deer/deer": (1, 1), "cat/cat": (2, 2), "deer/cat": (1, 2)}


def load_config(overrides: list[str]):
    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("maddpg_pmic", overrides=["env=wildlife_rescue", *overrides])
    check_config(cfg)
    return cfg


def build_env(cfg, num_envs: int, seed: int):
    """The training env of ``examples/maddpg_pmic.py`` (its transforms: the OU noise restarts each episode)."""
    cfg = cfg.copy()
    cfg.seed, cfg.env.num_envs = seed, num_envs
    return make_envs(cfg)[0]


def play(env, act, episodes: int) -> dict:
    """Play whole episodes with ``act(td, scenario) -> td``; per-episode outcomes and per-step rewards."""
    scenario = env.base_env._env.scenario
    num_envs = env.batch_size[0]
    outcomes, catch_step, closest, rewards = [], [], [], []
    for _ in range(-(-episodes // num_envs)):
        td = env.reset()
        animals = torch.stack([a.state.pos for a in scenario.world.landmarks], dim=1)  # [E, 3, 2]
        nearest = torch.full((num_envs, 2, len(ANIMALS)), float("inf"))
        caught_at = torch.full((num_envs, 2), -1)
        episode_rewards = []
        for step in range(scenario.episode_length):
            td = act(td, scenario)
            td = env.step(td)
            positions = torch.stack([a.state.pos for a in scenario.world.agents], dim=1)  # [E, 2, 2]
            distance = (animals.unsqueeze(1) - positions.unsqueeze(2)).norm(dim=-1)
            nearest = torch.minimum(nearest, distance)
            caught = td["next", "agents", "info", "caught"].squeeze(-1).long()
            caught_at = torch.where((caught != NOTHING) & (caught_at < 0), step + 1, caught_at)
            episode_rewards.append(td["next", "agents", "reward"][:, 0, 0])
            td = env.step_mdp(td)
        outcomes.append(caught)
        catch_step.append(caught_at)
        closest.append(nearest)
        rewards.append(torch.stack(episode_rewards, dim=1))
    return {
        "outcome": torch.cat(outcomes)[:episodes],  # [N, 2]
        "catch_step": torch.cat(catch_step)[:episodes],  # [N, 2], -1: no catch
        "closest": torch.cat(closest)[:episodes],  # [N, 2, 3]
        "rewards": torch.cat(rewards)[:episodes],  # [N, T]
    }


def head_for(targets):
    def act(td, scenario):
        actions = []
        for agent, target in zip(scenario.world.agents, targets):
            offset = scenario.world.landmarks[target].state.pos - agent.state.pos
            actions.append(offset / offset.norm(dim=-1, keepdim=True).clamp_min(1e-6))
        td["agents", "action"] = torch.stack(actions, dim=1)
        return td

    return act


def uniform_random(generator: torch.Generator):
    def act(td, scenario):
        shape = td["agents", "observation"].shape[:-1] + (2,)
        td["agents", "action"] = torch.rand(shape, generator=generator) * 2 - 1
        return td

    return act


def fresh_actor(env, cfg, seed: int):
    torch.manual_seed(seed)
    policy = example("maddpg_pmic").make_maddpg(env, cfg)[1]  # the actors and their exploration noise

    def act(td, scenario):
        with torch.no_grad():
            return policy(td)

    return act


def reachability(cfg, episodes: int, seed: int) -> list[str]:
    lines = [f"## 1. Reachability: both agents head at full force for their targets ({episodes} episodes each)", ""]
    lines += ["| scripted | ends as scripted | agent 0 catches at step | agent 1 catches at step | team reward |"]
    lines += ["|---|---|---|---|---|"]
    for name, targets in SCRIPTED.items():
        data = play(build_env(cfg, min(episodes, 256), seed), head_for(targets), episodes)
        hit = (data["outcome"] == torch.tensor(targets)).all(dim=-1).float().mean().item()
        steps = data["catch_step"].float()
        step_text = [
            f"{steps[:, i][steps[:, i] > 0].mean().item():.1f}" if (steps[:, i] > 0).any() else "never"
            for i in range(2)
        ]
        reward = data["rewards"].sum(dim=1)
        lines.append(
            f"| {name} | {hit:.3f} | {step_text[0]} | {step_text[1]} | {reward.mean().item():.2f} "
            f"(min {reward.min().item():.0f}, max {reward.max().item():.0f}) |"
        )
    return lines


def exploration(cfg, episodes: int, seeds: list[int]) -> list[str]:
    # name -> (seed, a function of the env that returns the policy's act)
    policies = {
        "uniform random actions": (seeds[0], lambda env: uniform_random(torch.Generator().manual_seed(seeds[0])))
    }
    noise = cfg.exploration
    scale = noise.ou_scale_init if noise.noise == "ou" else noise.sigma_init
    for seed in seeds:
        policies[f"fresh actor + {noise.noise} noise x{scale}, seed {seed}"] = (
            seed,
            lambda env, seed=seed: fresh_actor(env, cfg, seed),
        )
    lines = [f"## 2. What exploration meets ({episodes} episodes per policy)", ""]
    header = "| policy | " + " | ".join(f"agent {i}: {o}" for i in range(2) for o in OUTCOMES) + " |"
    lines += [header, "|---" * (1 + 2 * len(OUTCOMES)) + "|"]
    joint_lines = ["", "| policy | " + " | ".join(JOINT) + " | return > 0 | return < 0 | return = 0 | mean return |"]
    joint_lines.append("|---" * (5 + len(JOINT)) + "|")
    radius = build_env(cfg, 1, seeds[0]).base_env._env.scenario.catch_radius
    closest_lines = ["", f"Closest approach, median over episodes (catch radius {radius}):", ""]
    closest_lines += ["| policy | " + " | ".join(f"agent {i} to {a}" for i in range(2) for a in ANIMALS) + " |"]
    closest_lines.append("|---" * (1 + 2 * len(ANIMALS)) + "|")
    critic_lines = [
        "",
        f"## 3. What the critic sees: the transitions of those episodes ({cfg.env.max_steps} per episode)",
        "",
    ]
    critic_lines += ["| policy | rewards not zero | mean positive reward | mean negative reward |", "|---|---|---|---|"]
    for name, (seed, make_act) in policies.items():
        env = build_env(cfg, cfg.env.num_envs, seed)
        data = play(env, make_act(env), episodes)
        outcome = data["outcome"]
        per_agent = [(outcome[:, i] == o).float().mean().item() for i in range(2) for o in range(len(OUTCOMES))]
        lines.append(f"| {name} | " + " | ".join(f"{f:.3f}" for f in per_agent) + " |")
        joint = torch.bincount(joint_behaviour(outcome), minlength=len(JOINT)).double() / len(outcome)
        ret = data["rewards"].sum(dim=1)
        signs = [(ret > 0).float().mean().item(), (ret < 0).float().mean().item(), (ret == 0).float().mean().item()]
        joint_lines.append(
            f"| {name} | "
            + " | ".join(f"{f:.3f}" for f in joint.tolist())
            + " | "
            + " | ".join(f"{f:.3f}" for f in signs)
            + f" | {ret.mean().item():.2f} |"
        )
        median = data["closest"].median(dim=0).values
        closest_lines.append(
            f"| {name} | " + " | ".join(f"{median[i, a].item():.2f}" for i in range(2) for a in range(3)) + " |"
        )
        rewards = data["rewards"].flatten()
        positive, negative = rewards[rewards > 0], rewards[rewards < 0]
        critic_lines.append(
            f"| {name} | {(rewards != 0).float().mean().item():.4f} | "
            + (f"{positive.mean().item():.2f}" if len(positive) else "none")
            + " | "
            + (f"{negative.mean().item():.2f}" if len(negative) else "none")
            + " |"
        )
    return lines + joint_lines + closest_lines + critic_lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of examples/maddpg_pmic.py")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = load_config(args.overrides)
    seeds = [int(s) for s in args.seeds.split(",")]
    lines = [
        "# Wildlife Rescue diagnostics",
        "",
        f"Command: `python benchmarks/wildlife_diagnostics.py {' '.join(sys.argv[1:])}`",
        f"Scenario keywords: {dict(cfg.env.get('kwargs') or {}) or 'the defaults'}; exploration: "
        f"{cfg.exploration.noise}, {cfg.env.num_envs} envs.",
        "",
    ]
    lines += reachability(cfg, args.episodes, seeds[0]) + [""] + exploration(cfg, args.episodes, seeds)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
