"""PMIC-QMIX with TorchRL: QMIX from TorchRL's stock parts plus the PMIC plugin.

    python examples/qmix_pmic.py                          # VMAS simple_spread, discrete moves, PMIC on
    python examples/qmix_pmic.py pmic.enabled=false       # plain QMIX, everything else identical
    python examples/qmix_pmic.py qmix.mixer=vdn           # VDN instead of the QMIX mixer
    python examples/qmix_pmic.py env=wildlife_rescue      # or predator_prey, mpe2_simple_spread
    python examples/qmix_pmic.py env=smacv2 env.map=3s5z  # needs StarCraft II

QMIX: one Q-network shared by the agents (``MultiAgentMLP``), greedy actions
(``QValueModule``), epsilon-greedy collection (``EGreedyModule``), a mixer
(``QMixer`` on the global state, or ``VDNMixer``) and ``QMixerLoss`` with a target
network (TD(0), ``SoftUpdate``) on the team reward ``("next", "reward")``: the mean
of the agents' rewards. PMIC adds, as in ``maddpg_pmic.py``, the dual buffer, MINE
on D+ and the categorical CLUB on D- (both read the state and the one-hot joint
action), and the reward transform on the sampled batches.

QMIX is built in one call (``torchrl_pmic/experiments/qmix.py``); everything else
(PMIC's parts, logs, evaluation, checkpoints, resume, the curve and the summary) is
built as in the MADDPG example: ``conf/qmix_pmic.yaml`` uses its ``env/`` and
``logger/`` groups (schema: ``QMIXExperimentConfig``, which has no ``exploration`` node
and no ``train.actor_lr``: QMIX's learning rate is ``qmix.lr``).
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from torchrl.data import Categorical

from torchrl_pmic.experiments.config import (
    check_config,
    errors_as_one_line,
    hydra_errors_as_one_line,
    register_configs,
    resumed_config,
)
from torchrl_pmic.experiments.environments import make_collector, make_envs
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.pmic import build_replay_and_pmic
from torchrl_pmic.experiments.qmix import ACTION_ONE_HOT, build_qmix, with_team_reward
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="qmix_pmic")
def main(cfg) -> None:
    with errors_as_one_line():  # with resume=: the options the run was started with, read from its checkpoint
        cfg = resumed_config(cfg)
    set_threads(cfg)
    keep_freed_memory(cfg.keep_freed_memory)  # no page faults on each step's large temporary tensors
    with errors_as_one_line(ValueError, RuntimeError):
        check_config(cfg)
        try:
            env, eval_env = make_envs(cfg, continuous_actions=False)
        except TypeError as err:  # a factory without a discrete variant (MA-MuJoCo)
            raise ValueError(f"env={cfg.env.name} has no discrete-action variant, which QMIX needs ({err})") from None
        if not isinstance(env.full_action_spec["agents", "action"], Categorical):
            raise ValueError(
                f"env={cfg.env.name} has {type(env.full_action_spec['agents', 'action']).__name__} "
                f"actions; QMIX needs Categorical (discrete) ones"
            )
    torch.manual_seed(cfg.seed)

    # ---- QMIX, the replay buffer D and PMIC (its estimators read the state and the one-hot joint action)
    qmix = build_qmix(env, cfg)
    replay, pmic = build_replay_and_pmic(
        env,
        cfg,
        action_key=ACTION_ONE_HOT,
        reward_key=("next", "reward"),
        action_sizes=[qmix.n_actions] * cfg.env.n_agents,
    )

    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="qmix_pmic",
            stateful={**qmix.checkpoint_entries(), **(pmic.checkpoint_entries() if pmic is not None else {})},
            replay=replay,
            eval_env=eval_env,
            eval_policy=qmix.policy,
            title=f"{'PMIC-' if cfg.pmic.enabled else ''}{cfg.qmix.mixer.upper()} on {cfg.env.name}",
            pmic=pmic,
            to_replay=lambda data: with_team_reward(data).reshape(-1),  # what D holds (its refill on resume)
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(lambda: make_collector(env, qmix.policy_explore, cfg)):
        data = with_team_reward(data)
        qmix.anneal_noise(data.numel())
        replay.extend(data.reshape(-1))
        records = []
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            for _ in range(updates_per_batch):
                run.updates += 1
                record = {}
                if pmic is not None and pmic.due(run.updates):
                    record.update(pmic.estimator_step())  # MINE on D+, CLUB on D-
                batch = replay.sample()  # PMIC's transform has shaped its team reward
                record.update(qmix.update(batch))
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
        run.end_batch(data, {"train/epsilon": qmix.epsilon, **mean_metrics(records)})
    run.finish(pmic=cfg.pmic.enabled, mixer=cfg.qmix.mixer)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
