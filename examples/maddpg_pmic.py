"""PMIC-MADDPG with TorchRL: MADDPG from TorchRL's stock parts plus the PMIC plugin.

    python examples/maddpg_pmic.py                          # VMAS cooperative navigation, PMIC on
    python examples/maddpg_pmic.py pmic.enabled=false       # plain MADDPG, everything else identical
    python examples/maddpg_pmic.py env=mpe2_simple_spread   # PettingZoo mpe2 through PettingZooWrapper
    python examples/maddpg_pmic.py pmic.alpha=0             # ablation: minimise only (CLUB on D-)
    python examples/maddpg_pmic.py pmic.beta=0              # ablation: maximise only (MINE on D+)
    python examples/maddpg_pmic.py pmic.dual_buffer=false   # ablation: "w/o Du-PCB", both estimators on D
    python examples/maddpg_pmic.py resume=outputs/<date>/<time>   # continue a run (its own options) in its folder

Everything a run trains is built in this file, from TorchRL's stock parts and the plugin's:

- ``make_maddpg``: MADDPG. One deterministic tanh actor per agent, one centralised critic on
  every agent's observation and action (``MultiAgentMLP(centralized=True)``), ``DDPGLoss``
  with target networks, TD(0), ``SoftUpdate``, one Adam per side.
- ``make_replay_and_pmic``: the replay D and PMIC's parts:

  1. ``MINE`` and ``CLUB``: the estimators of the mutual information of the state ``s`` and
     the joint action ``u``;
  2. ``DualProgressiveReplayBuffer``: the replay D, plus D+ (best episodes) and D- (the rest);
  3. ``PMICRewardTransform`` on D: every sampled batch's reward gets
     ``alpha * MINE(s, u) - beta * CLUB(s, u)`` before the critic sees it;
  4. ``DualMILoss`` and its Adam: MINE trained on D+, CLUB on D-, every
     ``pmic.estimator_interval`` updates.

The loop at the end of ``main`` is one training iteration whole: collect, extend D, the
estimators' step (``DualMILoss`` -> backward -> Adam step), sample D (the transform shapes the
reward), ``DDPGLoss`` -> backward -> ``clip_grad_norm_`` per network -> the optimisers' steps
-> ``SoftUpdate``. :class:`~torchrl_pmic.experiments.run.Run` keeps the counters, logs,
evaluations, checkpoints and resume, and :meth:`~torchrl_pmic.experiments.run.Run.batches`
does two things between the batches it yields, which bit-for-bit resume rests on: it builds
the collector anew after every checkpoint (so that a resumed run collects what an
uninterrupted one does) and, on a resume from a compact checkpoint (one without D), first
refills D by collecting with the restored policy. Configs: ``conf/maddpg_pmic.yaml`` (schema:
``torchrl_pmic/experiments/config.py``). A run writes its logs, checkpoints,
``learning_curve.png`` and ``summary.json`` into Hydra's run directory. The benchmarks and
tests that need these parts load ``make_maddpg`` and ``make_replay_and_pmic`` from this file.
"""

from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhDelta, ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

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
from torchrl_pmic.experiments.exploration import anneal_noise, build_exploration
from torchrl_pmic.experiments.mechanism import action_determinism, estimate_quantiles
from torchrl_pmic.experiments.memory import keep_freed_memory
from torchrl_pmic.experiments.networks import clip_grad_norm_per_agent, mlp_kwargs
from torchrl_pmic.experiments.pmic import PMIC, state_key_of
from torchrl_pmic.experiments.run import Run, mean_metrics, set_threads

register_configs()

OBSERVATION, ACTION, REWARD = ("agents", "observation"), ("agents", "action"), ("next", "agents", "reward")


def make_maddpg(env, cfg):
    """MADDPG for ``env`` from the config's ``env``, ``model``, ``train`` and ``exploration`` nodes.

    Returns ``(policy, policy_explore, loss_module, target_updater, actor_optim, critic_optim)``:
    the deterministic actors (evaluation), the actors followed by the exploration noise
    (collection), ``DDPGLoss`` with the target networks, their ``SoftUpdate``, and the actors'
    and the critic's Adam. The networks are drawn from torch's generator in this order.
    """
    n_agents = cfg.env.n_agents
    obs_dim = env.observation_spec[OBSERVATION].shape[-1]
    action_spec = env.full_action_spec_unbatched[ACTION]
    action_dim = action_spec.shape[-1]
    mlp = mlp_kwargs(cfg.model, cfg.device)  # model.depth x model.hidden cells (or model.cells), model.activation
    actor_net = MultiAgentMLP(
        obs_dim, action_dim, n_agents, centralized=False, share_params=cfg.model.share_actor_params, **mlp
    )
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[OBSERVATION], out_keys=[("agents", "param")]),
        spec=env.full_action_spec_unbatched,
        in_keys=[("agents", "param")],
        out_keys=[ACTION],
        distribution_class=TanhDelta,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False,
    )
    # OU noise (exploration.noise=ou, the authors') or Gaussian, annealed per frame by the loop
    policy_explore = TensorDictSequential(policy, build_exploration(env, cfg))
    critic_net = MultiAgentMLP(obs_dim + action_dim, 1, n_agents, centralized=True, share_params=True, **mlp)
    critic = ValueOperator(critic_net, in_keys=[OBSERVATION, ACTION], out_keys=[("agents", "state_action_value")])
    loss_module = DDPGLoss(
        actor_network=policy, value_network=critic, delay_actor=cfg.train.target_actor, delay_value=True
    )
    loss_module.set_keys(
        state_action_value=("agents", "state_action_value"),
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
        list(loss_module.value_network_params.values(True, True)), lr=cfg.train.critic_lr, fused=True
    )
    target_updater = SoftUpdate(loss_module, tau=cfg.train.tau)
    return policy, policy_explore, loss_module, target_updater, actor_optim, critic_optim


def make_replay_and_pmic(env, cfg):
    """The replay D and, with ``pmic.enabled``, PMIC's parts for ``env``, from the config's ``train`` and
    ``pmic`` nodes, on ``cfg.device``.

    Returns ``(replay, pmic)``: D (whose checkpoints hold only its filled part) and a
    :class:`~torchrl_pmic.experiments.pmic.PMIC` holding the reward transform on D, ``DualMILoss``
    and its Adam; ``pmic`` is ``None`` with PMIC off, and D a plain ``TensorDictReplayBuffer``.
    """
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
            torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr, fused=True),
            estimator_interval=cfg.pmic.estimator_interval,
            compile=cfg.pmic.compile,  # torch.compile the estimators' step and the bonus
        )
    compact_storage_checkpoints(replay)  # checkpoints hold D's filled part only
    return replay, pmic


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

    # ---- MADDPG: the actors, their exploration noise, the critic, DDPGLoss, SoftUpdate, the optimisers
    policy, policy_explore, loss_module, target_updater, actor_optim, critic_optim = make_maddpg(env, cfg)

    # ---- the replay D and PMIC: MINE and CLUB, D+ and D- beside D, the reward transform on D, their loss
    replay, pmic = make_replay_and_pmic(env, cfg)

    # ---- counters, logs, evaluation, checkpoints; with resume=, the state of the run we continue
    with errors_as_one_line():  # e.g. resume= a checkpoint made with other options
        run = Run(
            cfg,
            HydraConfig.get().runtime.output_dir,
            name="maddpg_pmic",
            stateful={  # what a checkpoint holds beside D, D+, D- and the counters (the keys old checkpoints have)
                "policy": policy_explore,  # the actors and the noise's state
                "loss": loss_module,  # the actors, the critic, their target networks
                "actor_optim": actor_optim,
                "critic_optim": critic_optim,
                **({"mi_loss": pmic.mi_loss, "mi_optim": pmic.optimizer} if pmic is not None else {}),
            },
            replay=replay,
            eval_env=eval_env,
            eval_policy=policy,
            reward_key=REWARD,
            title=f"{'PMIC-MADDPG' if cfg.pmic.enabled else 'MADDPG'} on {cfg.env.name}",
            pmic=pmic,
            script=__file__,  # the stopped line's "continue with:" (in a submitit job, argv[0] is submitit's)
        )

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    max_grad_norm = cfg.train.max_grad_norm
    # MultiAgentMLP stacks the agents' actors along the first dim of every parameter: each is clipped on its own
    clip_actors = torch.nn.utils.clip_grad_norm_ if cfg.model.share_actor_params else clip_grad_norm_per_agent
    for data in run.batches(lambda: make_collector(env, policy_explore, cfg)):
        determinism = action_determinism(policy, data)  # a report: the noise added (no RNG drawn)
        anneal_noise(policy_explore[-1], data.numel())  # the noise's schedule, by the frames collected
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
                losses = loss_module(batch)  # DDPGLoss: the critic's TD(0) loss and the actors' loss
                # the actor loss reads the critic detached: one backward serves both
                (losses["loss_actor"] + losses["loss_value"]).backward()
                torch.nn.utils.clip_grad_norm_(critic_optim.param_groups[0]["params"], max_grad_norm)
                clip_actors(actor_optim.param_groups[0]["params"], max_grad_norm)
                critic_optim.step()
                critic_optim.zero_grad()
                actor_optim.step()
                actor_optim.zero_grad()
                target_updater.step()  # the target networks' Polyak update
                record.update(losses.detach())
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
