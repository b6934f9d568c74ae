"""The paper's Fig. 1d in miniature: what trained PMIC estimators say about each joint behaviour.

    python benchmarks/wildlife_mi.py outputs/reproduce/wildlife_rescue/pmic_maddpg \\
        --out benchmarks/results/wildlife_rescue

For every PMIC-MADDPG run of a Wildlife Rescue sweep (its final checkpoint), plays
scripted joint behaviours on fresh episodes (each agent heads at full force for its
animal, or stays put) and evaluates the run's trained MINE (lower bound, trained on D+)
and CLUB (upper bound, trained on D-) on their transitions, ``--batches`` batches of
``--batch-size`` transitions each, with the batch's own marginal samples. Writes
``mi_by_behaviour.csv`` (mean over runs and 95 % bootstrap interval per behaviour and
estimator) and ``mi_by_behaviour.png``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from reproduction.run_configs import load_committed_run_config
from reproduction.timing import example
from torchrl_pmic import joint_entry
from torchrl_pmic.envs import make_env
from torchrl_pmic.experiments.checkpoint import latest_checkpoint

#: behaviour -> (agent 0's target, agent 1's target); 0 tiger, 1 deer, 2 cat, None: stays put
BEHAVIOURS = {
    "tiger/tiger": (0, 0),
    "deer/deer": (1, 1),
    "cat/cat": (2, 2),
    "deer/cat": (1, 2),
    "tiger alone": (0, None),
}


def scripted_transitions(targets, num_envs: int, seed: int):
    """One episode per env of the scripted joint behaviour; the transitions, flattened."""
    env = make_env("wildlife_rescue", num_envs=num_envs, seed=seed)
    scenario = env.base_env._env.scenario
    td = env.reset()
    steps = []
    for _ in range(scenario.episode_length):
        actions = []
        for agent, target in zip(scenario.world.agents, targets):
            if target is None:
                actions.append(torch.zeros(num_envs, 2))
                continue
            offset = scenario.world.landmarks[target].state.pos - agent.state.pos
            actions.append(offset / offset.norm(dim=-1, keepdim=True).clamp_min(1e-6))
        td["agents", "action"] = torch.stack(actions, dim=1)
        td = env.step(td)
        steps.append(td.clone())
        td = env.step_mdp(td)
    return torch.stack(steps, dim=1).reshape(-1), env


def pmic_runs(sweep: Path) -> list[Path]:
    runs = []
    for config_file in sorted(sweep.glob("*/.hydra/config.yaml")):
        if OmegaConf.load(config_file).pmic.enabled:
            runs.append(config_file.parent.parent)
    if not runs:
        raise SystemExit(f"error: no PMIC run (pmic.enabled=true) under {sweep}")
    return runs


def estimates(run: Path, data: dict, batches: int, batch_size: int, generator: torch.Generator) -> dict:
    cfg = load_committed_run_config(run)
    env = next(iter(data.values()))[1]
    mi_loss = example("maddpg_pmic").make_replay_and_pmic(env, cfg)[1].mi_loss
    state = torch.load(latest_checkpoint(run / "checkpoints") / "state.pt", weights_only=True)
    mi_loss.load_state_dict(state["mi_loss"])
    mine, club = mi_loss.mine_loss.mine, mi_loss.club_loss.club
    out = {}
    with torch.no_grad():
        for name, (transitions, _) in data.items():
            values = {"MINE": [], "CLUB": []}
            for _ in range(batches):
                batch = transitions[torch.randint(len(transitions), (batch_size,), generator=generator)]
                s = joint_entry(batch, mi_loss.mine_loss.tensor_keys.state)
                u = joint_entry(batch, mi_loss.mine_loss.tensor_keys.action)
                values["MINE"].append(mine(s, u).mean().item())
                values["CLUB"].append(club(s, u).mean().item())
            out[name] = {key: float(np.mean(v)) for key, v in values.items()}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a Wildlife Rescue sweep folder with PMIC runs")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=256, help="scripted episodes per behaviour")
    parser.add_argument("--batches", type=int, default=8)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    generator = torch.Generator().manual_seed(args.seed)
    data = {name: scripted_transitions(targets, args.episodes, args.seed) for name, targets in BEHAVIOURS.items()}
    for name, (transitions, _) in data.items():
        final = transitions["next", "agents", "reward"][..., 0, 0].reshape(args.episodes, -1)[:, -1]
        print(f"{name:<12} scripted episodes end with team reward {final.unique().tolist()}")
    per_run = [estimates(run, data, args.batches, args.batch_size, generator) for run in pmic_runs(args.sweep)]
    rng = np.random.default_rng(args.seed)
    rows = []
    for name in BEHAVIOURS:
        for estimator in ("MINE", "CLUB"):
            values = np.array([run[name][estimator] for run in per_run])
            means = values[rng.integers(0, len(values), size=(2000, len(values)))].mean(axis=1)
            rows.append(
                {
                    "behaviour": name,
                    "estimator": estimator,
                    "runs": len(values),
                    "mean": float(values.mean()),
                    "ci_low": float(np.percentile(means, 2.5)),
                    "ci_high": float(np.percentile(means, 97.5)),
                }
            )
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "mi_by_behaviour.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, args.out / "mi_by_behaviour.png")
    for row in rows:
        print(
            f"{row['behaviour']:<12} {row['estimator']}: {row['mean']:.3f} [{row['ci_low']:.3f}, {row['ci_high']:.3f}]"
        )


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    width = 0.38
    for k, estimator in enumerate(("MINE", "CLUB")):
        mine = [row for row in rows if row["estimator"] == estimator]
        x = np.arange(len(mine)) + (k - 0.5) * width
        means = np.array([row["mean"] for row in mine])
        errors = np.array(
            [[row["mean"] - row["ci_low"] for row in mine], [row["ci_high"] - row["mean"] for row in mine]]
        )
        ax.bar(x, means, width, yerr=errors, capsize=3, label=f"{estimator} ({'D+' if estimator == 'MINE' else 'D-'})")
    ax.set_xticks(np.arange(len(BEHAVIOURS)), list(BEHAVIOURS))
    ax.set_ylabel("estimate of I(s; u) (nats)")
    ax.set_title("Trained PMIC estimators on scripted Wildlife Rescue behaviours")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
