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
of the agents' rewards. PMIC adds, as in ``maddpg_pmic.py`` and each built below, MINE
and CLUB (here ``CategoricalCLUB``: both read the state and the one-hot joint action the
collection policy writes), the dual buffer (D+ and D- beside the replay D), the reward
transform on D's sampled batches and ``DualMILoss``, MINE trained on D+ and CLUB on D-.

QMIX is built in one call (``torchrl_pmic/experiments/qmix.py``); the set-up order, the
loop and what :class:`~torchrl_pmic.experiments.run.Run` does around it (counters, logs,
evaluation, checkpoints, resume; the collector built anew after each checkpoint and D
refilled on a compact resume, by ``Run.batches``) are those of the MADDPG example.
``conf/qmix_pmic.yaml`` uses its ``env/`` and ``logger/`` groups (schema:
``QMIXExperimentConfig``, which has no ``exploration`` node and no ``train.actor_lr``:
QMIX's learning rate is ``qmix.lr``).
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer

from torchrl_pmic import MINE, CategoricalCLUB, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic.experiments.checkpoint import compact_storage_checkpoints
from torchrl_pmic.experiments.config import (
    check_config,
    errors_as_one_line,
    hydra_errors_as_one_line,
    register_configs,
    resumed_config,
)
from torchrl_pmic.experiments.environments import make_collector, make_envs
from torchrl_pmic.experiments.mechanism import estimate_quantiles, greedy_share
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.networks import adam
from torchrl_pmic.experiments.pmic import PMIC, state_key_of
from torchrl_pmic.experiments.qmix import ACTION_ONE_HOT, build_qmix, with_team_reward
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()

TEAM_REWARD = ("next", "reward")  # with_team_reward writes it: the agents' mean reward


@hydra.main(version_base="1.3", config_path="../conf", config_name="qmix_pmic")
def main(cfg) -> None:
    # ---- the options (with resume=: those the run was started with, read from its checkpoint)
    with errors_as_one_line():
        cfg = resumed_config(cfg)
        check_config(cfg)
    set_threads(cfg)
    keep_freed_memory(cfg.keep_freed_memory)  # no page faults on each step's large temporary tensors
    torch.manual_seed(cfg.seed)

    # ---- environments: training (vectorised) and evaluation (one episode per env), discrete actions
    with errors_as_one_line(ValueError, RuntimeError):  # e.g. an env whose simulator is not installed
        try:
            env, eval_env = make_envs(cfg, continuous_actions=False)
        except TypeError as err:  # a factory without a discrete variant (MA-MuJoCo)
            raise ValueError(f"env={cfg.env.name} has no discrete-action variant, which QMIX needs ({err})") from None
        if not isinstance(env.full_action_spec["agents", "action"], Categorical):
            raise ValueError(
                f"env={cfg.env.name} has {type(env.full_action_spec['agents', 'action']).__name__} "
                f"actions; QMIX needs Categorical (discrete) ones"
            )

    # ---- QMIX: the Q-network, epsilon-greedy collection, the mixer, QMixerLoss, the optimiser
    qmix = build_qmix(env, cfg)

    # ---- the replay D and PMIC: MINE and CLUB, D+ and D- beside D, the reward transform on D, their loss
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = None
    if not cfg.pmic.enabled:  # plain QMIX (or VDN)
        replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
    else:
        state_key = state_key_of(env)  # s: the env's global "state" where it has one, else every agent's observation
        state_dim = env.observation_spec[state_key].shape[env.batch_dims :].numel()
        action_sizes = [qmix.n_actions] * cfg.env.n_agents  # u: the one-hot joint action, one block per agent
        club = CategoricalCLUB(state_dim, action_sizes, hidden_dim=cfg.pmic.club.hidden)
        mine = MINE(
            state_dim,
            sum(action_sizes),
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
                reward_key=TEAM_REWARD,
                done_key=("next", "done"),
                positive_batch_size=cfg.pmic.batch_size,
                negative_batch_size=cfg.pmic.batch_size,
                estimator_keys=[state_key, ACTION_ONE_HOT],  # D+ and D- keep only what the estimators read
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
            action_key=ACTION_ONE_HOT,
            reward_key=TEAM_REWARD,
            warmup=cfg.pmic.warmup_transitions,
            weights=cfg.pmic.weights,
            scale_momentum=cfg.pmic.scale_momentum,
            estimate_floor=cfg.pmic.estimate_floor,
            mine_bonus_floor=cfg.pmic.mine_bonus_floor,  # null: MINE's value as it is (the paper)
        ).to(cfg.device)
        replay.append_transform(transform)  # shapes the team reward of every batch D samples
        mi_loss = DualMILoss(mine, club).to(cfg.device)  # on the device before Adam takes its parameters
        mi_loss.set_keys(state=state_key, action=ACTION_ONE_HOT)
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
            name="qmix_pmic",
            stateful={**qmix.checkpoint_entries(), **(pmic.checkpoint_entries() if pmic is not None else {})},
            replay=replay,
            eval_env=eval_env,
            eval_policy=qmix.policy,
            title=f"{'PMIC-' if cfg.pmic.enabled else ''}{cfg.qmix.mixer.upper()} on {cfg.env.name}",
            pmic=pmic,
            to_replay=lambda data: with_team_reward(data).reshape(-1),  # what D holds (its refill on resume)
            script=__file__,  # the stopped line's "continue with:" (in a submitit job, argv[0] is submitit's)
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(lambda: make_collector(env, qmix.policy_explore, cfg)):
        data = with_team_reward(data)
        greedy = greedy_share(data)  # a report: the share of greedy actions collected
        qmix.anneal_noise(data.numel())
        replay.extend(data.reshape(-1))  # flat; D+/D- tell episodes apart by ("collector", "traj_ids")
        records = []
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            for update in run.count_updates(updates_per_batch):
                record = {}
                if pmic is not None and pmic.due(update):
                    record.update(pmic.estimator_step())  # DualMILoss: MINE on D+, CLUB on D-; backward, Adam step
                batch = replay.sample()  # PMIC's transform has shaped its team reward
                record.update(qmix.update(batch))
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
            if pmic is not None and records:  # a report: MINE's, CLUB's per-sample quantiles on the last batches
                records[-1].update(estimate_quantiles(pmic, batch))
        run.end_batch(data, {"train/epsilon": qmix.epsilon, **greedy, **mean_metrics(records)})
    run.finish(pmic=cfg.pmic.enabled, mixer=cfg.qmix.mixer)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
