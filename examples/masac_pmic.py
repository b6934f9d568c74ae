"""PMIC-MASAC with TorchRL: multi-agent SAC from TorchRL's stock parts plus the PMIC plugin.

    python examples/masac_pmic.py                          # VMAS simple_spread, PMIC on
    python examples/masac_pmic.py pmic.enabled=false       # plain MASAC, everything else identical
    python examples/masac_pmic.py masac.num_qvalue_nets=1  # single Q: the paper's fix on Wildlife Rescue
    python examples/masac_pmic.py env=wildlife_rescue      # or any continuous env of conf/env/

Everything a run trains is built in this file, from TorchRL's stock parts and the plugin's:

- ``make_masac``: MASAC. One stochastic tanh-Gaussian actor per agent (``ProbabilisticActor``
  with ``TanhNormal``), a centralised Q critic on every agent's observation and action
  (``MultiAgentMLP(centralized=True)``, ``masac.num_qvalue_nets`` copies: 2 is SAC's double Q,
  1 the paper's single-Q fix for Wildlife Rescue), ``SACLoss`` with a learned (or fixed)
  entropy temperature, TD(0), ``SoftUpdate``.
- ``make_replay_and_pmic``: exactly as in ``maddpg_pmic.py``, MINE and CLUB, the dual buffer
  (D+ and D- beside the replay D), the reward transform on D's sampled batches and
  ``DualMILoss``, MINE trained on D+ and CLUB on D-.

The loop at the end of ``main`` is one training iteration whole: collect, extend D, the
estimators' step, sample D, ``SACLoss`` -> backward -> ``clip_grad_norm_`` per network -> the
optimisers' steps -> ``SoftUpdate``. The set-up order and what
:class:`~torchrl_pmic.experiments.run.Run` does around the loop (counters, logs, evaluation,
checkpoints, resume; the collector built anew after each checkpoint and D refilled on a
compact resume, by ``Run.batches``, which bit-for-bit resume rests on) are those of the MADDPG
example. ``conf/masac_pmic.yaml`` (schema ``MASACExperimentConfig``: no ``exploration`` node,
SAC explores with its stochastic policy). The benchmarks and tests that need these parts load
``make_masac`` and ``make_replay_and_pmic`` from this file.
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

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
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.networks import mlp_kwargs
from torchrl_pmic.experiments.pmic import PMIC, state_key_of
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()

OBSERVATION, ACTION, REWARD = ("agents", "observation"), ("agents", "action"), ("next", "agents", "reward")


def make_masac(env, cfg):
    """MASAC for ``env`` from the config's ``env``, ``model``, ``train`` and ``masac`` nodes.

    Returns ``(policy, loss_module, target_updater, actor_optim, critic_optim, alpha_optim)``: the
    stochastic actors (collection; evaluation takes their mode), ``SACLoss`` with the target
    critics, their ``SoftUpdate``, and the actors', the critics' and the temperature's Adam
    (``alpha_optim`` is ``None`` with ``masac.fixed_alpha``). The networks are drawn from
    torch's generator in this order.
    """
    n_agents = cfg.env.n_agents
    obs_dim = env.observation_spec[OBSERVATION].shape[-1]
    action_spec = env.full_action_spec_unbatched[ACTION]
    action_dim = action_spec.shape[-1]
    mlp = mlp_kwargs(cfg.model, cfg.device)  # model.depth x model.hidden cells (or model.cells), model.activation
    actor_net = nn.Sequential(
        MultiAgentMLP(
            obs_dim, 2 * action_dim, n_agents, centralized=False, share_params=cfg.model.share_actor_params, **mlp
        ),
        NormalParamExtractor(),
    )
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[OBSERVATION], out_keys=[("agents", "loc"), ("agents", "scale")]),
        spec=env.full_action_spec_unbatched,
        in_keys=[("agents", "loc"), ("agents", "scale")],
        out_keys=[ACTION],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )
    critic_net = MultiAgentMLP(obs_dim + action_dim, 1, n_agents, centralized=True, share_params=True, **mlp)
    critic = ValueOperator(critic_net, in_keys=[OBSERVATION, ACTION], out_keys=[("agents", "state_action_value")])
    loss_module = SACLoss(
        policy,
        critic,
        num_qvalue_nets=cfg.masac.num_qvalue_nets,
        alpha_init=cfg.masac.alpha_init,
        fixed_alpha=cfg.masac.fixed_alpha,
        action_spec=env.full_action_spec_unbatched,
        delay_qvalue=True,
    )
    loss_module.set_keys(
        state_action_value=("agents", "state_action_value"),
        action=ACTION,
        reward=("agents", "reward"),
        done=("agents", "done"),
        terminated=("agents", "terminated"),
    )
    loss_module.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    # fused: one kernel for all of a network's tensors (on the CPU torch otherwise loops over them in Python)
    actor_optim = torch.optim.Adam(
        list(loss_module.actor_network_params.values(True, True)), lr=cfg.train.actor_lr, fused=True
    )
    critic_optim = torch.optim.Adam(
        list(loss_module.qvalue_network_params.values(True, True)), lr=cfg.train.critic_lr, fused=True
    )
    alpha_optim = None
    if not cfg.masac.fixed_alpha:
        alpha_optim = torch.optim.Adam([loss_module.log_alpha], lr=cfg.masac.alpha_lr, fused=True)
    target_updater = SoftUpdate(loss_module, tau=cfg.train.tau)
    return policy, loss_module, target_updater, actor_optim, critic_optim, alpha_optim


def make_replay_and_pmic(env, cfg):
    """The replay D and, with ``pmic.enabled``, PMIC's parts for ``env``, from the config's ``train`` and
    ``pmic`` nodes, on ``cfg.device``.

    Returns ``(replay, pmic)``: D (whose checkpoints hold only its filled part) and a
    :class:`~torchrl_pmic.experiments.pmic.PMIC` holding the reward transform on D, ``DualMILoss``
    and its Adam; ``pmic`` is ``None`` with PMIC off, and D a plain ``TensorDictReplayBuffer``.
    """
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = None
    if not cfg.pmic.enabled:  # plain MASAC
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
            torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr, fused=True),
            estimator_interval=cfg.pmic.estimator_interval,
            compile=cfg.pmic.compile,  # torch.compile the estimators' step and the bonus
        )
    compact_storage_checkpoints(replay)  # checkpoints hold D's filled part only
    return replay, pmic


@hydra.main(version_base="1.3", config_path="../conf", config_name="masac_pmic")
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

    # ---- MASAC: the stochastic actors, the Q critics, SACLoss, SoftUpdate, the optimisers
    policy, loss_module, target_updater, actor_optim, critic_optim, alpha_optim = make_masac(env, cfg)

    # ---- the replay D and PMIC: MINE and CLUB, D+ and D- beside D, the reward transform on D, their loss
    replay, pmic = make_replay_and_pmic(env, cfg)

    # ---- counters, logs, evaluation, checkpoints; with resume=, the state of the run we continue
    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="masac_pmic",
            stateful={  # what a checkpoint holds beside D, D+, D- and the counters (the keys old checkpoints have)
                "policy": policy,
                "loss": loss_module,  # the actors, the critics, the target critics, the temperature
                "actor_optim": actor_optim,
                "critic_optim": critic_optim,
                "alpha_optim": alpha_optim,  # None (not saved) with masac.fixed_alpha
                **({"mi_loss": pmic.mi_loss, "mi_optim": pmic.optimizer} if pmic is not None else {}),
            },
            replay=replay,
            eval_env=eval_env,
            eval_policy=policy,
            reward_key=REWARD,
            title=f"{'PMIC-' if cfg.pmic.enabled else ''}MASAC on {cfg.env.name}",
            pmic=pmic,
            script=__file__,  # the stopped line's "continue with:" (in a submitit job, argv[0] is submitit's)
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    max_grad_norm = cfg.train.max_grad_norm
    for data in run.batches(lambda: make_collector(env, policy, cfg)):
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
                batch = replay.sample()  # PMIC's transform has shaped its reward
                losses = loss_module(batch)  # SACLoss: the actors', the critics' and the temperature's losses
                (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
                torch.nn.utils.clip_grad_norm_(critic_optim.param_groups[0]["params"], max_grad_norm)
                critic_optim.step()
                critic_optim.zero_grad()
                torch.nn.utils.clip_grad_norm_(actor_optim.param_groups[0]["params"], max_grad_norm)
                actor_optim.step()
                actor_optim.zero_grad()
                if alpha_optim is not None:
                    alpha_optim.step()
                    alpha_optim.zero_grad()
                target_updater.step()  # the target critics' Polyak update
                record.update(losses.detach())
                if pmic is not None:
                    record.update(pmic.bonus_record(batch))  # the bonus and its MINE and CLUB terms
                records.append(record)
        run.end_batch(data, mean_metrics(records))
    run.finish(pmic=cfg.pmic.enabled, num_qvalue_nets=cfg.masac.num_qvalue_nets)


if __name__ == "__main__":
    with hydra_errors_as_one_line():  # a misspelled option, a wrong type, an unknown env=: one error: line
        main()
