"""PMIC-MADDPG with TorchRL: MADDPG from TorchRL's stock parts plus the PMIC plugin.

    python examples/maddpg_pmic.py                          # VMAS cooperative navigation, PMIC on
    python examples/maddpg_pmic.py pmic.enabled=false       # plain MADDPG, everything else identical
    python examples/maddpg_pmic.py env=mpe2_simple_spread   # PettingZoo mpe2 through PettingZooWrapper
    python examples/maddpg_pmic.py pmic.alpha=0             # ablation: minimise only (CLUB on D-)
    python examples/maddpg_pmic.py pmic.beta=0              # ablation: maximise only (MINE on D+)
    python examples/maddpg_pmic.py pmic.dual_buffer=false   # ablation: "w/o Du-PCB", both estimators on D
    python examples/maddpg_pmic.py resume=outputs/<date>/<time>   # continue a run from its last checkpoint

MADDPG: one deterministic tanh actor per agent, one centralised critic on every
agent's observation and action (``MultiAgentMLP(centralized=True)``),
``DDPGLoss`` with target networks, TD(0), ``SoftUpdate``. PMIC adds:

1. ``DualProgressiveReplayBuffer``: the replay D, plus D+ (best episodes) and D- (the rest);
2. ``DualMILoss``: MINE trained on D+, CLUB on D-, every ``pmic.interval`` updates;
3. ``PMICRewardTransform`` on D: every sampled batch's reward gets
   ``alpha * MINE(s, u) - beta * CLUB(s, u)`` before the critic sees it.

Configs: ``conf/`` (schema: ``torchrl_pmic/config.py``). A run writes its logs,
checkpoints, ``learning_curve.png`` and ``summary.json`` into Hydra's run directory.
"""
from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.modules import (AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, ProbabilisticActor, TanhDelta,
                             ValueOperator)
from torchrl.modules.models.multiagent import MultiAgentMLP
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from torchrl_pmic import experiment
from torchrl_pmic.config import check_config, register_configs
from torchrl_pmic.recipe import build_replay_and_pmic, update_step
from torchrl_pmic.training import Run, clip_grad_norm_per_agent, make_envs, mean_metrics, set_threads

register_configs()

OBSERVATION, ACTION, REWARD = ("agents", "observation"), ("agents", "action"), ("agents", "reward")
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


def build_maddpg(env, cfg):
    """Actors (with exploration noise), the centralised critic and the DDPG loss."""
    n_agents = cfg.env.n_agents
    obs_dim = env.observation_spec[OBSERVATION].shape[-1]
    action_spec = env.full_action_spec_unbatched[ACTION]
    action_dim = action_spec.shape[-1]
    cells = list(cfg.model.cells) if cfg.model.cells else [cfg.model.hidden] * cfg.model.depth
    mlp = dict(num_cells=cells, activation_class=ACTIVATIONS[cfg.model.activation], device=cfg.device)
    actor_net = MultiAgentMLP(obs_dim, action_dim, n_agents, centralized=False,
                              share_params=cfg.model.share_actor_params, **mlp)
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[OBSERVATION], out_keys=[("agents", "param")]),
        spec=env.full_action_spec_unbatched,
        in_keys=[("agents", "param")],
        out_keys=[ACTION],
        distribution_class=TanhDelta,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False,
    )
    policy_explore = TensorDictSequential(policy, build_exploration(env, cfg))
    critic_net = MultiAgentMLP(obs_dim + action_dim, 1, n_agents, centralized=True, share_params=True, **mlp)
    critic = ValueOperator(critic_net, in_keys=[OBSERVATION, ACTION], out_keys=[("agents", "state_action_value")])
    loss = DDPGLoss(actor_network=policy, value_network=critic, delay_actor=cfg.train.target_actor,
                    delay_value=True)
    loss.set_keys(state_action_value=("agents", "state_action_value"), reward=REWARD,
                  done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return policy, policy_explore, loss


def build_exploration(env, cfg):
    """The exploration noise added to the actions (annealed by the training loop, per frame).

    ``exploration.noise=ou`` (default, the authors' schedule): an Ornstein-Uhlenbeck process
    per agent and env (theta 0.15, sigma 0.2, dt 1), reset at every episode start (the env's
    ``InitTracker``), scaled by 0.3 annealed linearly to 0. ``gaussian``: N(0, sigma) per
    action, sigma annealed linearly. Either way the action is then clamped to its bounds.
    """
    spec, explore = env.full_action_spec_unbatched, cfg.exploration
    if explore.noise == "ou":
        return OrnsteinUhlenbeckProcessModule(  # it adds its own entries to the spec: give it a copy
            spec=spec.clone(), action_key=ACTION, device=cfg.device, eps_init=explore.ou_scale_init,
            eps_end=explore.ou_scale_end, annealing_num_steps=explore.annealing_frames,
            theta=explore.ou_theta, sigma=explore.ou_sigma, dt=1.0,
        )
    return AdditiveGaussianModule(
        spec=spec, action_key=ACTION, device=cfg.device, sigma_init=explore.sigma_init,
        sigma_end=explore.sigma_end, annealing_num_steps=explore.annealing_frames,
    )


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg) -> None:
    try:
        check_config(cfg, HydraConfig.get().overrides.task)
    except ValueError as err:
        raise SystemExit(f"error: {err}")
    set_threads(cfg)
    torch.manual_seed(cfg.seed)

    # ---- environments: training (vectorised) and evaluation (one episode per env)
    env, eval_env = make_envs(cfg)

    # ---- MADDPG, the replay buffer and PMIC
    policy, policy_explore, loss = build_maddpg(env, cfg)
    actor_params = list(loss.actor_network_params.values(True, True))
    critic_params = list(loss.value_network_params.values(True, True))
    # fused=True: one kernel for all of a network's tensors (on the CPU torch otherwise loops over them)
    actor_optim = torch.optim.Adam(actor_params, lr=cfg.train.actor_lr, fused=True)
    critic_optim = torch.optim.Adam(critic_params, lr=cfg.train.critic_lr, fused=True)
    target_updater = SoftUpdate(loss, tau=cfg.train.tau)
    replay, mi_loss = build_replay_and_pmic(env, cfg, action_key=ACTION, reward_key=("next", *REWARD))
    experiment.compact_storage_checkpoints(replay)  # checkpoints hold the filled part only
    mi_optim = torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr, fused=True) if mi_loss is not None else None

    # ---- logs, evaluation, checkpoints; with resume=, the state of the run we continue
    run = Run(cfg, HydraConfig.get().runtime.output_dir, name="maddpg_pmic",
              stateful={"policy": policy_explore, "loss": loss, "actor_optim": actor_optim,
                        "critic_optim": critic_optim, "mi_loss": mi_loss, "mi_optim": mi_optim},
              replay=replay, eval_env=eval_env, eval_policy=policy, reward_key=("next", *REWARD),
              title=f"{'PMIC-MADDPG' if cfg.pmic.enabled else 'MADDPG'} on {cfg.env.name}")

    def make_collector():  # Run.batches builds it anew after every checkpoint, for an exact resume
        return Collector(env, policy_explore, frames_per_batch=cfg.collector.frames_per_batch,
                         total_frames=-1, device=cfg.device, auto_register_policy_transforms=False)

    def maddpg_step(batch) -> dict:
        losses = loss(batch)
        # DDPGLoss detaches the critic inside the actor loss: one backward serves both
        (losses["loss_actor"] + losses["loss_value"]).backward()
        # the gradient norm is clipped per network, as the authors do: the critic, then each actor
        torch.nn.utils.clip_grad_norm_(critic_params, cfg.train.max_grad_norm)
        if cfg.model.share_actor_params:
            torch.nn.utils.clip_grad_norm_(actor_params, cfg.train.max_grad_norm)
        else:  # MultiAgentMLP stacks the agents' actors along the first dim of every parameter
            clip_grad_norm_per_agent(actor_params, cfg.train.max_grad_norm)
        for optim in (critic_optim, actor_optim):
            optim.step()
            optim.zero_grad()
        target_updater.step()
        return losses

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(make_collector):
        experiment.anneal_noise(policy_explore[-1], data.numel())  # = .step(frames), without its per-frame loop
        replay.extend(data.reshape(-1))  # flat; D+/D- tell episodes apart by ("collector", "traj_ids")
        metrics = {}
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            records = []
            for _ in range(updates_per_batch):  # estimators every pmic.interval, then MADDPG on a shaped batch
                run.updates += 1
                records.append(update_step(replay, maddpg_step, mi_loss=mi_loss, mi_optim=mi_optim,
                                           pmic_cfg=cfg.pmic, update=run.updates))
            metrics = mean_metrics(records)
        run.end_batch(data, metrics)
    run.finish(pmic=cfg.pmic.enabled)


if __name__ == "__main__":
    main()
