"""PMIC-QMIX with TorchRL: QMIX from TorchRL's stock parts plus the PMIC plugin.

    python examples/qmix_pmic.py                          # VMAS simple_spread, discrete moves, PMIC on
    python examples/qmix_pmic.py pmic.enabled=false       # plain QMIX, everything else identical
    python examples/qmix_pmic.py qmix.mixer=vdn           # VDN instead of the QMIX mixer
    python examples/qmix_pmic.py env=wildlife_rescue      # or predator_prey, mpe2_simple_spread
    python examples/qmix_pmic.py env=smacv2 env.map=3s5z  # needs StarCraft II

Everything a run trains is built in this file, from TorchRL's stock parts and the plugin's:

- ``make_qmix``: QMIX. One Q-network shared by the agents (``MultiAgentMLP``), greedy actions
  (``QValueModule``), epsilon-greedy collection (``EGreedyModule``), a mixer (``QMixer`` on
  the global state, or ``VDNMixer``) and ``QMixerLoss`` with a target network (TD(0),
  ``SoftUpdate``) on the team reward ``("next", "reward")``: the mean of the agents' rewards.
- ``make_replay_and_pmic``: as in ``maddpg_pmic.py``, MINE and CLUB (here ``CategoricalCLUB``:
  both read the state and the one-hot joint action the collection policy writes), the dual
  buffer (D+ and D- beside the replay D), the reward transform on D's sampled batches and
  ``DualMILoss``, MINE trained on D+ and CLUB on D-.

The loop at the end of ``main`` is one training iteration whole: collect, extend D, the
estimators' step, sample D, ``QMixerLoss`` -> backward -> ``clip_grad_norm_`` -> Adam step ->
``SoftUpdate``. The set-up order and what :class:`~torchrl_pmic.experiments.run.Run` does
around the loop (counters, logs, evaluation, checkpoints, resume; the collector built anew
after each checkpoint and D refilled on a compact resume, by ``Run.batches``, which
bit-for-bit resume rests on) are those of the MADDPG example. ``conf/qmix_pmic.yaml`` uses
its ``env/`` and ``logger/`` groups (schema: ``QMIXExperimentConfig``, which has no
``exploration`` node and no ``train.actor_lr``: QMIX's learning rate is ``qmix.lr``). The
benchmarks and tests that need these parts load ``make_qmix`` and ``make_replay_and_pmic``
from this file.
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import EGreedyModule, MultiAgentMLP, QMixer, QValueModule, SafeSequential, VDNMixer
from torchrl.objectives import QMixerLoss, SoftUpdate, ValueEstimators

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
from torchrl_pmic.experiments.exploration import anneal_noise
from torchrl_pmic.experiments.mechanism import estimate_quantiles, greedy_share
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.networks import mlp_kwargs
from torchrl_pmic.experiments.pmic import PMIC, state_key_of
from torchrl_pmic.experiments.qmix import ACTION_ONE_HOT, TEAM_REWARD, OneHotAction, with_team_reward
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()

OBSERVATION, ACTION = ("agents", "observation"), ("agents", "action")  # TEAM_REWARD: the agents' mean reward


def make_qmix(env, cfg):
    """QMIX (``qmix.mixer=qmix``) or VDN for ``env`` (Categorical actions) from the config's ``env``,
    ``model``, ``train`` and ``qmix`` nodes.

    Returns ``(policy, policy_explore, loss_module, target_updater, optim)``: the greedy Q policy
    (evaluation), epsilon-greedy then the one-hot action (collection), ``QMixerLoss`` with the
    target network, its ``SoftUpdate``, and the Q-network's and the mixer's Adam. The networks
    are drawn from torch's generator in this order.
    """
    action_spec = env.full_action_spec_unbatched[ACTION]
    n_actions = action_spec.space.n
    mask = ("agents", "action_mask") if ("agents", "action_mask") in env.observation_spec.keys(True) else None
    q_net = MultiAgentMLP(
        env.observation_spec[OBSERVATION].shape[-1],
        n_actions,
        cfg.env.n_agents,
        centralized=False,
        share_params=True,
        **mlp_kwargs(cfg.model, cfg.device),  # model.depth x model.hidden cells (or model.cells), model.activation
    )
    policy = SafeSequential(
        TensorDictModule(q_net, in_keys=[OBSERVATION], out_keys=[("agents", "action_value")]),
        QValueModule(
            action_value_key=("agents", "action_value"),
            action_mask_key=mask,
            out_keys=[ACTION, ("agents", "action_value"), ("agents", "chosen_action_value")],
            spec=env.full_action_spec_unbatched,
            action_space=None,
        ),
    )
    explore = EGreedyModule(
        env.full_action_spec_unbatched,
        eps_init=cfg.qmix.eps_init,
        eps_end=cfg.qmix.eps_end,
        annealing_num_steps=cfg.qmix.eps_annealing_frames,
        action_key=ACTION,
        action_mask_key=mask,
        device=cfg.device,
    )
    # the one-hot joint action the estimators read, written after the epsilon-greedy choice
    one_hot = TensorDictModule(OneHotAction(n_actions), in_keys=[ACTION], out_keys=[ACTION_ONE_HOT])
    policy_explore = TensorDictSequential(policy, explore, one_hot)

    state_key = state_key_of(env)
    if cfg.qmix.mixer == "qmix":
        mixer = TensorDictModule(
            QMixer(
                state_shape=env.observation_spec_unbatched[state_key].shape,
                mixing_embed_dim=cfg.qmix.mixing_embed_dim,
                n_agents=cfg.env.n_agents,
                device=cfg.device,
            ),
            in_keys=[("agents", "chosen_action_value"), state_key],
            out_keys=["chosen_action_value"],
        )
    else:
        mixer = TensorDictModule(
            VDNMixer(n_agents=cfg.env.n_agents, device=cfg.device),
            in_keys=[("agents", "chosen_action_value")],
            out_keys=["chosen_action_value"],
        )
    loss_module = QMixerLoss(policy, mixer, delay_value=True, action_space=action_spec)
    loss_module.set_keys(
        action_value=("agents", "action_value"),
        local_value=("agents", "chosen_action_value"),
        global_value="chosen_action_value",
        action=ACTION,
    )
    loss_module.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    # fused: one kernel for all of a network's tensors (on the CPU torch otherwise loops over them in Python)
    optim = torch.optim.Adam(loss_module.parameters(), lr=cfg.qmix.lr, fused=True)
    target_updater = SoftUpdate(loss_module, tau=cfg.train.tau)
    return policy, policy_explore, loss_module, target_updater, optim


def make_replay_and_pmic(env, cfg):
    """The replay D and, with ``pmic.enabled``, PMIC's parts for ``env`` (Categorical actions), from the
    config's ``train`` and ``pmic`` nodes, on ``cfg.device``.

    Returns ``(replay, pmic)``: D (whose checkpoints hold only its filled part) and a
    :class:`~torchrl_pmic.experiments.pmic.PMIC` holding the reward transform on D's team reward,
    ``DualMILoss`` and its Adam; ``pmic`` is ``None`` with PMIC off, and D a plain
    ``TensorDictReplayBuffer``.
    """
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = None
    if not cfg.pmic.enabled:  # plain QMIX (or VDN)
        replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
    else:
        state_key = state_key_of(env)  # s: the env's global "state" where it has one, else every agent's observation
        state_dim = env.observation_spec[state_key].shape[env.batch_dims :].numel()
        n_actions = env.full_action_spec_unbatched[ACTION].space.n
        action_sizes = [n_actions] * cfg.env.n_agents  # u: the one-hot joint action, one block per agent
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
            torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr, fused=True),
            estimator_interval=cfg.pmic.estimator_interval,
            compile=cfg.pmic.compile,  # torch.compile the estimators' step and the bonus
        )
    compact_storage_checkpoints(replay)  # checkpoints hold D's filled part only
    return replay, pmic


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

    # ---- QMIX: the Q-network, epsilon-greedy collection, the mixer, QMixerLoss, SoftUpdate, the optimiser
    policy, policy_explore, loss_module, target_updater, optim = make_qmix(env, cfg)

    # ---- the replay D and PMIC: MINE and CLUB, D+ and D- beside D, the reward transform on D, their loss
    replay, pmic = make_replay_and_pmic(env, cfg)

    # ---- counters, logs, evaluation, checkpoints; with resume=, the state of the run we continue
    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="qmix_pmic",
            stateful={  # what a checkpoint holds beside D, D+, D- and the counters (the keys old checkpoints have)
                "policy": policy_explore,  # the Q-network and epsilon
                "loss": loss_module,  # the Q-network, the mixer, their target networks
                "optim": optim,
                **({"mi_loss": pmic.mi_loss, "mi_optim": pmic.optimizer} if pmic is not None else {}),
            },
            replay=replay,
            eval_env=eval_env,
            eval_policy=policy,
            title=f"{'PMIC-' if cfg.pmic.enabled else ''}{cfg.qmix.mixer.upper()} on {cfg.env.name}",
            pmic=pmic,
            to_replay=lambda data: with_team_reward(data).reshape(-1),  # what D holds (its refill on resume)
            script=__file__,  # the stopped line's "continue with:" (in a submitit job, argv[0] is submitit's)
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(lambda: make_collector(env, policy_explore, cfg)):
        data = with_team_reward(data)
        greedy = greedy_share(data)  # a report: the share of greedy actions collected
        anneal_noise(policy_explore[1], data.numel())  # epsilon's schedule, by the frames collected
        replay.extend(data.reshape(-1))  # flat; D+/D- tell episodes apart by ("collector", "traj_ids")
        records = []
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            for update in run.count_updates(updates_per_batch):
                record = {}
                if pmic is not None and update % cfg.pmic.estimator_interval == 0:
                    # the estimators: MINE on a batch of D+, CLUB on one of D- (a side whose weight is 0 left out)
                    mi_batch = pmic.estimator_batch()
                    if mi_batch is not None:
                        mi_losses = pmic.mi_loss(mi_batch)  # DualMILoss
                        (mi_losses.get("loss_mine", 0) + mi_losses.get("loss_club", 0)).backward()
                        pmic.optimizer.step()
                        pmic.optimizer.zero_grad()
                        record.update(mi_losses.detach())
                batch = replay.sample()  # PMIC's transform has shaped its team reward
                losses = loss_module(batch)  # QMixerLoss: the TD(0) loss through the mixer
                losses["loss"].backward()
                torch.nn.utils.clip_grad_norm_(loss_module.parameters(), cfg.train.max_grad_norm)
                optim.step()
                optim.zero_grad()
                target_updater.step()  # the target network's Polyak update
                record.update(losses.detach())
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
            if pmic is not None and records:  # a report: MINE's, CLUB's per-sample quantiles on the last batches
                records[-1].update(estimate_quantiles(pmic, batch))
        run.end_batch(data, {"train/epsilon": float(policy_explore[1].eps), **greedy, **mean_metrics(records)})
    run.finish(pmic=cfg.pmic.enabled, mixer=cfg.qmix.mixer)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
