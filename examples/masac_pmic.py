"""PMIC-MASAC with TorchRL: multi-agent SAC from TorchRL's stock parts plus the PMIC plugin.

    python examples/masac_pmic.py                          # VMAS simple_spread, PMIC on
    python examples/masac_pmic.py pmic.enabled=false       # plain MASAC, everything else identical
    python examples/masac_pmic.py masac.num_qvalue_nets=1  # single Q: the paper's fix on Wildlife Rescue
    python examples/masac_pmic.py env=wildlife_rescue      # or any continuous env of conf/env/

MASAC: one stochastic tanh-Gaussian actor per agent (``ProbabilisticActor`` with
``TanhNormal``), a centralised Q critic on every agent's observation and action
(``MultiAgentMLP(centralized=True)``, ``masac.num_qvalue_nets`` copies: 2 is SAC's
double Q), ``SACLoss`` with a learned entropy temperature, TD(0), ``SoftUpdate``.
PMIC adds the dual buffer, MINE on D+, CLUB on D- and the reward transform on the
sampled batches, exactly as in ``maddpg_pmic.py``. MASAC is built in one call
(``torchrl_pmic/experiments/masac.py``); everything else is built as in that example
(``conf/masac_pmic.yaml``, schema ``MASACExperimentConfig``: no ``exploration`` node,
SAC explores with its stochastic policy).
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
from torchrl_pmic.experiments.masac import build_masac
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.pmic import build_replay_and_pmic
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="masac_pmic")
def main(cfg) -> None:
    with errors_as_one_line():  # with resume=: the options the run was started with, read from its checkpoint
        cfg = resumed_config(cfg)
    set_threads(cfg)
    keep_freed_memory(cfg.keep_freed_memory)  # no page faults on each step's large temporary tensors
    with errors_as_one_line(ValueError, RuntimeError):
        check_config(cfg)
        env, eval_env = make_envs(cfg)
    torch.manual_seed(cfg.seed)

    # ---- MASAC, the replay buffer D and PMIC
    masac = build_masac(env, cfg)
    replay, pmic = build_replay_and_pmic(
        env, cfg, action_key=("agents", "action"), reward_key=("next", "agents", "reward")
    )

    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="masac_pmic",
            stateful={**masac.checkpoint_entries(), **(pmic.checkpoint_entries() if pmic is not None else {})},
            replay=replay,
            eval_env=eval_env,
            eval_policy=masac.policy,
            title=f"{'PMIC-' if cfg.pmic.enabled else ''}MASAC on {cfg.env.name}",
            pmic=pmic,
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(lambda: make_collector(env, masac.policy, cfg)):
        replay.extend(data.reshape(-1))
        records = []
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            for _ in range(updates_per_batch):
                run.updates += 1
                record = {}
                if pmic is not None and pmic.due(run.updates):
                    record.update(pmic.estimator_step())  # MINE on D+, CLUB on D-
                batch = replay.sample()  # PMIC's transform has shaped its reward
                record.update(masac.update(batch))
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
        run.end_batch(data, mean_metrics(records))
    run.finish(pmic=cfg.pmic.enabled, num_qvalue_nets=cfg.masac.num_qvalue_nets)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
