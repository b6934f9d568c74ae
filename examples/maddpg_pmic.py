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
``DDPGLoss`` with target networks, TD(0), ``SoftUpdate``. PMIC adds, each built below:

1. ``MINE`` and ``CLUB``: the estimators of the mutual information of the state ``s`` and
   the joint action ``u``;
2. ``DualProgressiveReplayBuffer``: the replay D, plus D+ (best episodes) and D- (the rest);
3. ``PMICRewardTransform`` on D: every sampled batch's reward gets
   ``alpha * MINE(s, u) - beta * CLUB(s, u)`` before the critic sees it;
4. ``DualMILoss``: MINE trained on D+, CLUB on D-, every ``pmic.estimator_interval`` updates
   (:meth:`~torchrl_pmic.experiments.pmic.PMIC.estimator_step`: one loss, one backward, one
   Adam step).

MADDPG is built in one call (``torchrl_pmic/experiments/maddpg.py``);
:class:`~torchrl_pmic.experiments.run.Run` keeps the counters, logs, evaluations,
checkpoints and resume. The loop below is the whole of training but for what
:meth:`~torchrl_pmic.experiments.run.Run.batches` does between the batches it yields: it
builds the collector anew after every checkpoint (so that a resumed run collects what an
uninterrupted one does) and, on a resume from a compact checkpoint (one without D), first
refills D by collecting with the restored policy. Configs: ``conf/maddpg_pmic.yaml`` (schema:
``torchrl_pmic/experiments/config.py``). A run writes its logs, checkpoints,
``learning_curve.png`` and ``summary.json`` into Hydra's run directory.
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_pmic import CLUB, MINE, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic.experiments.checkpoint import compact_storage_checkpoints
from torchrl_pmic.experiments.config import (
    check_config,
    errors_as_one_line,
    hydra_errors_as_one_line,
    register_configs,
    resumed_config,
)
from torchrl_pmic.experiments.environments import make_collector, make_envs
from torchrl_pmic.experiments.maddpg import build_maddpg
from torchrl_pmic.experiments.mechanism import action_determinism, estimate_quantiles
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.networks import adam
from torchrl_pmic.experiments.pmic import PMIC, state_key_of
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()

ACTION, REWARD = ("agents", "action"), ("next", "agents", "reward")


@hydra.main(version_base="1.3", config_path="../conf", config_name="maddpg_pmic")
def main(cfg) -> None:
    # ---- the options (with resume=: those the run was started with, read from its checkpoint)
    with errors_as_one_line():
        cfg = resumed_config(cfg)
        check_config(cfg)
    set_threads(cfg)
    keep_freed_memory(cfg.keep_freed_memory)  # no page faults on each step's large temporary tensors
    torch.manual_seed(cfg.seed)

    # ---- environments: training (vectorised) and evaluation (one episode per env)
    with errors_as_one_line(ValueError, RuntimeError):  # e.g. an env whose simulator is not installed
        env, eval_env = make_envs(cfg)

    # ---- MADDPG: the actors, their exploration noise, the critic, DDPGLoss, the optimisers
    maddpg = build_maddpg(env, cfg)

    # ---- the replay D and PMIC: MINE and CLUB, D+ and D- beside D, the reward transform on D, their loss
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = None
    if not cfg.pmic.enabled:  # plain MADDPG
        replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
    else:
        state_key = state_key_of(env)  # s: the env's global "state" where it has one, else every agent's observation
        state_dim = env.observation_spec[state_key].shape[env.batch_dims :].numel()
        action_dim = env.full_action_spec[ACTION].shape[env.batch_dims :].numel()  # u: the joint action
        club = CLUB(state_dim, action_dim, hidden_dim=cfg.pmic.club.hidden, log_var_bound=cfg.pmic.club.log_var_bound)
        mine = MINE(
            state_dim,
            action_dim,
            hidden_dim=cfg.pmic.mine.hidden,
            embed_dim=cfg.pmic.mine.embed_dim,
            bound=cfg.pmic.mine.bound,
            activate_embeddings=cfg.pmic.mine.activate_embeddings,
            marginals=cfg.pmic.mine.marginals,
            implementation=cfg.pmic.mine.implementation,
        )
        if cfg.pmic.dual_buffer:
            replay = DualProgressiveReplayBuffer(
                storage=storage,
                batch_size=cfg.train.batch_size,
                positive_capacity=cfg.pmic.positive_capacity,
                negative_capacity=cfg.pmic.negative_capacity,
                window=cfg.pmic.window,
                segment_length=cfg.pmic.segment_length,
                reward_key=REWARD,
                done_key=("next", "done"),
                positive_batch_size=cfg.pmic.batch_size,
                negative_batch_size=cfg.pmic.batch_size,
                estimator_keys=[state_key, ACTION],  # D+ and D- keep only what the estimators read
                positive_ties=cfg.pmic.positive_ties,
            )
        else:  # the ablation "w/o Du-PCB": one ordinary buffer feeds both estimators
            replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
        transform = PMICRewardTransform(
            mine,
            club,
            alpha=cfg.pmic.alpha,
            beta=cfg.pmic.beta,
            state_key=state_key,
            action_key=ACTION,
            reward_key=REWARD,
            warmup=cfg.pmic.warmup_transitions,
            weights=cfg.pmic.weights,
            scale_momentum=cfg.pmic.scale_momentum,
            estimate_floor=cfg.pmic.estimate_floor,
            mine_bonus_floor=cfg.pmic.mine_bonus_floor,  # null: MINE's value as it is (the paper)
        ).to(cfg.device)
        replay.append_transform(transform)  # shapes the reward of every batch D samples
        mi_loss = DualMILoss(mine, club).to(cfg.device)  # on the device before Adam takes its parameters
        mi_loss.set_keys(state=state_key, action=ACTION)
        pmic = PMIC(
            replay,
            transform,
            mi_loss,
            adam(mi_loss.parameters(), cfg.pmic.lr),
            estimator_interval=cfg.pmic.estimator_interval,
            compile=cfg.pmic.compile,  # torch.compile the estimators' step and the bonus
        )
    compact_storage_checkpoints(replay)  # checkpoints hold D's filled part only

    # ---- counters, logs, evaluation, checkpoints; with resume=, the state of the run we continue
    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="maddpg_pmic",
            stateful={**maddpg.checkpoint_entries(), **(pmic.checkpoint_entries() if pmic is not None else {})},
            replay=replay,
            eval_env=eval_env,
            eval_policy=maddpg.policy,
            reward_key=REWARD,
            title=f"{'PMIC-MADDPG' if cfg.pmic.enabled else 'MADDPG'} on {cfg.env.name}",
            pmic=pmic,
            script=__file__,  # the stopped line's "continue with:" (in a submitit job, argv[0] is submitit's)
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(lambda: make_collector(env, maddpg.policy_explore, cfg)):
        determinism = action_determinism(maddpg.policy, data)  # a report: the noise added (no RNG drawn)
        maddpg.anneal_noise(data.numel())
        replay.extend(data.reshape(-1))  # flat; D+/D- tell episodes apart by ("collector", "traj_ids")
        records = []
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            for update in run.count_updates(updates_per_batch):
                record = {}
                if pmic is not None and pmic.due(update):
                    record.update(pmic.estimator_step())  # DualMILoss: MINE on D+, CLUB on D-; backward, Adam step
                batch = replay.sample()  # PMIC's transform has shaped its reward
                record.update(maddpg.update(batch))
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
            if pmic is not None and records:  # a report: MINE's, CLUB's per-sample quantiles on the last batches
                records[-1].update(estimate_quantiles(pmic, batch))
        run.end_batch(data, {**determinism, **mean_metrics(records)})
    run.finish(pmic=cfg.pmic.enabled)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
