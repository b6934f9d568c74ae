"""What PMIC's bonus pays each joint behaviour on Wildlife Rescue, against what the task pays.

    python benchmarks/wildlife_bonus.py RUN_DIR --out benchmarks/results/wildlife_rescue_bonus/RUN.md

``RUN_DIR`` is a PMIC-MADDPG run of ``examples/maddpg_pmic.py env=wildlife_rescue`` with a
checkpoint holding its replay (a full checkpoint, ``checkpoint.enabled=true``); its config is
read from ``RUN_DIR/.hydra/config.yaml`` and the run's estimators, actors and buffers from its
latest checkpoint. Two measurements, both with the estimators as the run left them:

1. **The replay D as the critic sees it.** D is cut into random batches of
   ``train.batch_size`` (each transition once), and the reward transform's bonus
   ``alpha * MINE(s, u) - beta * CLUB(s, u)`` is computed on each batch, exactly as on a
   sampled batch. Per episode (``("collector", "traj_ids")``): the task return, the bonus
   summed over its steps, and the two parts of ``-beta * CLUB``; per joint outcome (what each
   agent holds at the episode's end), their means.
2. **Scripted behaviours in D's batches.** Episodes of scripted play (both agents head for
   the tiger, the deer or the cat; both stand still; the run's own deterministic actors), each
   chunk of their transitions placed in a batch filled up with transitions drawn from D, so
   that every transition's bonus has D's samples as its marginals.

CLUB's per-sample value splits in two (:meth:`torchrl_pmic.CLUB.bound_parts`),
``CLUB_i = charge_i - payment_i``: the charge depends on the state only (how far CLUB's
predicted action lies from the batch's actions), the payment on the action's distance from
that prediction. So ``-beta * CLUB_i`` charges the state ``beta * charge_i`` and pays the
action ``beta * payment_i``.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import torch
from omegaconf import OmegaConf

from reproduction.timing import example
from torchrl_pmic.entries import joint_entry
from torchrl_pmic.envs.wildlife_rescue import OUTCOMES
from torchrl_pmic.experiments.checkpoint import load_checkpoint
from torchrl_pmic.experiments.config import MADDPGExperimentConfig
from torchrl_pmic.experiments.environments import make_envs

ACTION = ("agents", "action")
REWARD = ("next", "agents", "reward")
CAUGHT = ("next", "agents", "info", "caught")
#: scripted joint behaviours: agent 0's and agent 1's target, 0 tiger, 1 deer, 2 cat; None: stand still
SCRIPTED = {"tiger/tiger": (0, 0), "deer/deer": (1, 1), "cat/cat": (2, 2), "stand still": None}
#: what :func:`parts` returns per sample
PARTS = ("bonus", "mine", "club_state", "club_action")
COLUMNS = [
    "episodes ending",
    "episodes",
    "task return",
    "PMIC bonus",
    "alpha x MINE",
    "-beta x CLUB: state charge",
    "-beta x CLUB: action payment",
    "task + bonus",
]


def load_run(run_dir: Path):
    """The run's config, env, deterministic actors, replay and PMIC parts (``examples/maddpg_pmic.py``'s builders),
    with its latest checkpoint loaded."""
    cfg = OmegaConf.merge(
        OmegaConf.structured(MADDPGExperimentConfig), OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    )
    if not cfg.pmic.enabled or cfg.env.name != "wildlife_rescue":
        raise ValueError(
            f"{run_dir} is not a PMIC run on wildlife_rescue (env {cfg.env.name}, pmic.enabled {cfg.pmic.enabled})."
        )
    torch.manual_seed(cfg.seed)
    env, _ = make_envs(cfg)
    builders = example("maddpg_pmic")
    policy, policy_explore, loss_module, _, actor_optim, critic_optim = builders.make_maddpg(env, cfg)
    replay, pmic = builders.make_replay_and_pmic(env, cfg)
    state = load_checkpoint(run_dir / "checkpoints", replay)
    if state["replay_restored"] != "full":
        raise ValueError(f"{run_dir}'s checkpoint holds no replay (a compact one): run it with a full checkpoint.")
    entries = {  # the example's checkpoint keys
        "policy": policy_explore,
        "loss": loss_module,
        "actor_optim": actor_optim,
        "critic_optim": critic_optim,
        "mi_loss": pmic.mi_loss,
        "mi_optim": pmic.optimizer,
    }
    for key, module in entries.items():
        module.load_state_dict(state[key])
    return cfg, env, policy, replay, pmic, state["frames"]


@torch.no_grad()
def parts(transform, batch) -> dict[str, torch.Tensor]:
    """Per sample of ``batch``: the bonus as the transform computes it, its MINE term and CLUB's two parts."""
    state = joint_entry(batch, transform.state_key, what="state")
    action = joint_entry(batch, transform.action_key, what="action")
    charge, payment = transform.club.bound_parts(state, action)
    return {
        "bonus": transform.bonus(batch),
        "mine": transform.alpha * transform.mine(state, action),
        "club_state": -transform.beta * charge,
        "club_action": transform.beta * payment,
    }


def replay_by_episode(replay, transform, batch_size: int, generator) -> dict[str, torch.Tensor]:
    """Measurement 1: per episode of D, the task return and the sums of the bonus's parts."""
    data = replay.storage[: len(replay)]
    order = torch.randperm(len(replay), generator=generator)
    usable = (len(order) // batch_size) * batch_size  # whole batches only: every marginal pool is full-sized
    sums = {name: torch.zeros(len(replay)) for name in PARTS}
    for start in range(0, usable, batch_size):
        index = order[start : start + batch_size]
        for name, value in parts(transform, data[index]).items():
            sums[name][index] = value
    keep = order[:usable]
    traj = data["collector", "traj_ids"][keep].long()
    ids, inverse = torch.unique(traj, return_inverse=True)
    steps = torch.zeros(len(ids)).index_add_(0, inverse, torch.ones(len(keep)))
    out = {"steps": steps}
    out["return"] = torch.zeros(len(ids)).index_add_(0, inverse, data[REWARD][keep][:, 0, 0])
    for name, value in sums.items():
        out[name] = torch.zeros(len(ids)).index_add_(0, inverse, value[keep])
    # the outcome at the episode's last step: what each agent holds when the reward is paid
    done = data["next", "done"][keep].reshape(len(keep), -1).any(-1)
    caught = data[CAUGHT][keep].reshape(len(keep), 2).long()
    outcome = torch.full((len(ids), 2), -1, dtype=torch.long)
    outcome[inverse[done]] = caught[done]
    out["outcome"] = outcome
    return out


def scripted_act(env, targets):
    scenario = env.base_env._env.scenario

    def act(td):
        if targets is None:
            td[ACTION] = torch.zeros(td["agents", "observation"].shape[:-1] + (2,))
            return td
        actions = []
        for agent, target in zip(scenario.world.agents, targets):
            offset = scenario.world.landmarks[target].state.pos - agent.state.pos
            actions.append(offset / offset.norm(dim=-1, keepdim=True).clamp_min(1e-6))
        td[ACTION] = torch.stack(actions, dim=1)
        return td

    return act


@torch.no_grad()
def scripted_in_batches(env, act, replay, transform, batch_size: int, episodes: int, generator) -> dict:
    """Measurement 2: ``episodes`` episodes of ``act``; per episode the task return and the bonus's sums."""
    num_envs = env.batch_size[0]
    per_episode: dict[str, list] = defaultdict(list)
    chunk = 64  # of the scripted transitions per batch; the rest of the batch comes from D
    for _ in range(-(-episodes // num_envs)):
        td = env.reset()
        steps = []
        for _ in range(env.base_env._env.scenario.episode_length):
            td = act(td)
            td = env.step(td)
            steps.append(td.select("agents", "next").clone())
            td = env.step_mdp(td)
        rollout = torch.stack(steps, dim=1)  # [E, T]
        flat = rollout.reshape(-1)
        values = {name: torch.zeros(flat.numel()) for name in PARTS}
        for start in range(0, flat.numel(), chunk):
            own = flat[start : start + chunk]
            pool = replay.storage[torch.randint(len(replay), (batch_size - own.numel(),), generator=generator)]
            keys = (transform.state_key, transform.action_key)
            batch = torch.cat([own.select(*keys), pool.select(*keys)])
            for name, value in parts(transform, batch).items():
                values[name][start : start + own.numel()] = value[: own.numel()]
        shape = rollout.shape
        per_episode["return"].append(rollout[REWARD][..., 0, 0].sum(1))
        per_episode["outcome"].append(rollout[CAUGHT][:, -1].reshape(num_envs, 2).long())
        for name, value in values.items():
            per_episode[name].append(value.reshape(shape).sum(1))
    return {name: torch.cat(value)[:episodes] for name, value in per_episode.items()}


def outcome_name(pair) -> str:
    return "/".join(OUTCOMES[int(i)] if i >= 0 else "?" for i in pair)


def table(rows: dict[str, torch.Tensor], group_of, title: str) -> list[str]:
    groups = defaultdict(list)
    for i in range(len(rows["return"])):
        groups[group_of(i)].append(i)
    lines = [
        title,
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    for name, index in sorted(groups.items(), key=lambda item: -len(item[1])):
        index = torch.tensor(index)
        mean = {key: float(value[index].mean()) for key, value in rows.items() if key not in ("outcome", "steps")}
        lines.append(
            f"| {name} | {len(index)} | {mean['return']:.2f} | {mean['bonus']:.2f} | {mean['mine']:.3f} | "
            f"{mean['club_state']:.2f} | {mean['club_action']:.2f} | {mean['return'] + mean['bonus']:.2f} |"
        )
    return lines + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=200, help="scripted episodes per behaviour")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    generator = torch.Generator().manual_seed(args.seed)
    cfg, env, policy, replay, pmic, frames = load_run(args.run_dir)
    transform = pmic.transform
    lines = [
        f"# PMIC's bonus per joint behaviour: {args.run_dir.name} at {frames} frames",
        "",
        f"`python benchmarks/wildlife_bonus.py {args.run_dir} --episodes {args.episodes} --seed {args.seed}`; "
        f"alpha {transform.alpha}, beta {transform.beta}, D {len(replay)} transitions, "
        f"D+ {len(replay.positive)}, D- {len(replay.negative)}, bonus {'on' if transform.active else 'off (warm-up)'}. "
        f"Every figure is a mean per episode ({cfg.env.max_steps} steps), summed over its steps.",
        "",
    ]
    episodes = replay_by_episode(replay, transform, cfg.train.batch_size, generator)
    complete = episodes["steps"] == cfg.env.max_steps
    episodes = {key: value[complete] for key, value in episodes.items()}
    lines += table(
        episodes,
        lambda i: outcome_name(episodes["outcome"][i]),
        f"## 1. The replay D ({int(complete.sum())} whole episodes), by what each agent holds at the end "
        "(agent 0/agent 1)",
    )
    policies = {name: scripted_act(env, targets) for name, targets in SCRIPTED.items()}

    def own_actors(td):
        return policy(td)

    policies["the run's actors (deterministic)"] = own_actors
    for name, act in policies.items():
        rows = scripted_in_batches(env, act, replay, transform, cfg.train.batch_size, args.episodes, generator)
        lines += table(
            rows, lambda i, rows=rows: outcome_name(rows["outcome"][i]), f"## 2. {name} ({args.episodes} episodes)"
        )
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
