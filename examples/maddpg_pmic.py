"""PMIC-MADDPG with TorchRL: MADDPG from TorchRL's stock parts plus the PMIC plugin.

    python examples/maddpg_pmic.py                          # VMAS cooperative navigation, PMIC on
    python examples/maddpg_pmic.py pmic.enabled=false       # plain MADDPG, everything else identical
    python examples/maddpg_pmic.py env=mpe2_simple_spread   # PettingZoo mpe2 through PettingZooWrapper
    python examples/maddpg_pmic.py pmic.alpha=0             # ablation: minimise only (CLUB on D-)
    python examples/maddpg_pmic.py pmic.beta=0              # ablation: maximise only (MINE on D+)
    python examples/maddpg_pmic.py pmic.dual_buffer=false   # ablation: "w/o Du-PCB", both estimators on D
    python examples/maddpg_pmic.py resume=outputs/<date>/<time>   # continue a run (its own options) in its folder

MADDPG: one deterministic tanh actor per agent, one centralised critic on every
agent's observation and action (``MultiAgentMLP(centralized=True)``),
``DDPGLoss`` with target networks, TD(0), ``SoftUpdate``. PMIC adds:

1. ``DualProgressiveReplayBuffer``: the replay D, plus D+ (best episodes) and D- (the rest);
2. ``DualMILoss``: MINE trained on D+, CLUB on D-, every ``pmic.estimator_interval`` updates;
3. ``PMICRewardTransform`` on D: every sampled batch's reward gets
   ``alpha * MINE(s, u) - beta * CLUB(s, u)`` before the critic sees it.

The loop below is the whole of training. MADDPG is built in one call
(``torchrl_pmic/experiments/maddpg.py``), PMIC's parts in another
(``torchrl_pmic/experiments/pmic.py``); :class:`~torchrl_pmic.experiments.run.Run` keeps
the logs, evaluations, checkpoints and resume. Configs: ``conf/config.yaml`` (schema:
``torchrl_pmic/experiments/config.py``). A run writes its logs, checkpoints,
``learning_curve.png`` and ``summary.json`` into Hydra's run directory.
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig

from torchrl_pmic.experiments.config import (
    check_config,
    errors_as_one_line,
    hydra_errors_as_one_line,
    register_configs,
    resumed_config,
)
from torchrl_pmic.experiments.environments import make_collector, make_envs
from torchrl_pmic.experiments.maddpg import build_maddpg
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.pmic import build_replay_and_pmic
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg) -> None:
    with errors_as_one_line():
        cfg = resumed_config(cfg)  # with resume=: the options the run was started with, read from its checkpoint
        check_config(cfg)
    set_threads(cfg)
    keep_freed_memory(cfg.keep_freed_memory)  # no page faults on each step's large temporary tensors
    torch.manual_seed(cfg.seed)

    # ---- environments: training (vectorised) and evaluation (one episode per env)
    with errors_as_one_line(ValueError, RuntimeError):  # e.g. an env whose simulator is not installed
        env, eval_env = make_envs(cfg)

    # ---- MADDPG, the replay buffer D and PMIC (D+ and D-, MINE and CLUB, the reward transform on D)
    maddpg = build_maddpg(env, cfg)
    replay, pmic = build_replay_and_pmic(
        env, cfg, action_key=("agents", "action"), reward_key=("next", "agents", "reward")
    )

    # ---- logs, evaluation, checkpoints; with resume=, the state of the run we continue
    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="maddpg_pmic",
            stateful={**maddpg.checkpoint_entries(), **(pmic.checkpoint_entries() if pmic is not None else {})},
            replay=replay,
            eval_env=eval_env,
            eval_policy=maddpg.policy,
            reward_key=("next", "agents", "reward"),
            title=f"{'PMIC-MADDPG' if cfg.pmic.enabled else 'MADDPG'} on {cfg.env.name}",
            pmic=pmic,
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(lambda: make_collector(env, maddpg.policy_explore, cfg)):
        maddpg.anneal_noise(data.numel())
        replay.extend(data.reshape(-1))  # flat; D+/D- tell episodes apart by ("collector", "traj_ids")
        records = []
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            for _ in range(updates_per_batch):
                run.updates += 1
                record = {}
                if pmic is not None and pmic.due(run.updates):
                    record.update(pmic.estimator_step())  # MINE on D+, CLUB on D-
                batch = replay.sample()  # PMIC's transform has shaped its reward
                record.update(maddpg.update(batch))
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
        run.end_batch(data, mean_metrics(records))
    run.finish(pmic=cfg.pmic.enabled)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
