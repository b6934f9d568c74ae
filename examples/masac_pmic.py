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
sampled batches, exactly as in ``maddpg_pmic.py``; everything but the algorithm is
that example's too (``conf/masac_pmic.yaml``, :class:`torchrl_pmic.training.Run`).
"""
from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.modules.models.multiagent import MultiAgentMLP
from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

from torchrl_pmic import experiment
from torchrl_pmic.config import check_config, register_configs
from torchrl_pmic.recipe import build_replay_and_pmic, update_step
from torchrl_pmic.training import Run, make_envs, mean_metrics, set_threads

register_configs()

OBSERVATION, ACTION, REWARD = ("agents", "observation"), ("agents", "action"), ("agents", "reward")
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


def build_masac(env, cfg):
    """The stochastic actors, the centralised Q critic(s) and the SAC loss."""
    n_agents = cfg.env.n_agents
    obs_dim = env.observation_spec[OBSERVATION].shape[-1]
    action_spec = env.full_action_spec_unbatched[ACTION]
    action_dim = action_spec.shape[-1]
    cells = list(cfg.model.cells) if cfg.model.cells else [cfg.model.hidden] * cfg.model.depth
    mlp = dict(num_cells=cells, activation_class=ACTIVATIONS[cfg.model.activation], device=cfg.device)
    actor_net = nn.Sequential(
        MultiAgentMLP(obs_dim, 2 * action_dim, n_agents, centralized=False,
                      share_params=cfg.model.share_actor_params, **mlp),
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
    loss = SACLoss(policy, critic, num_qvalue_nets=cfg.masac.num_qvalue_nets, alpha_init=cfg.masac.alpha_init,
                   fixed_alpha=cfg.masac.fixed_alpha, action_spec=env.full_action_spec_unbatched, delay_qvalue=True)
    loss.set_keys(state_action_value=("agents", "state_action_value"), action=ACTION, reward=REWARD,
                  done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return policy, loss


@hydra.main(version_base="1.3", config_path="../conf", config_name="masac_pmic")
def main(cfg) -> None:
    set_threads(cfg)
    try:
        check_config(cfg, HydraConfig.get().overrides.task)
        env, eval_env = make_envs(cfg)
    except (ValueError, RuntimeError) as err:
        raise SystemExit(f"error: {err}")
    torch.manual_seed(cfg.seed)

    # ---- MASAC, the replay buffer and PMIC
    policy, loss = build_masac(env, cfg)
    actor_params = list(loss.actor_network_params.values(True, True))
    critic_params = list(loss.qvalue_network_params.values(True, True))
    actor_optim = torch.optim.Adam(actor_params, lr=cfg.train.actor_lr, fused=True)
    critic_optim = torch.optim.Adam(critic_params, lr=cfg.train.critic_lr, fused=True)
    alpha_optim = (None if cfg.masac.fixed_alpha
                   else torch.optim.Adam([loss.log_alpha], lr=cfg.masac.alpha_lr, fused=True))
    target_updater = SoftUpdate(loss, tau=cfg.train.tau)
    replay, mi_loss = build_replay_and_pmic(env, cfg, action_key=ACTION, reward_key=("next", *REWARD))
    experiment.compact_storage_checkpoints(replay)
    mi_optim = torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr, fused=True) if mi_loss is not None else None

    run = Run(cfg, HydraConfig.get().runtime.output_dir, name="masac_pmic",
              stateful={"policy": policy, "loss": loss, "actor_optim": actor_optim, "critic_optim": critic_optim,
                        "alpha_optim": alpha_optim, "mi_loss": mi_loss, "mi_optim": mi_optim},
              replay=replay, eval_env=eval_env, eval_policy=policy,
              title=f"{'PMIC-' if cfg.pmic.enabled else ''}MASAC on {cfg.env.name}")

    def make_collector():  # Run.batches builds it anew after every checkpoint, for an exact resume
        return Collector(env, policy, frames_per_batch=cfg.collector.frames_per_batch,
                         total_frames=-1, device=cfg.device, auto_register_policy_transforms=False)

    def masac_step(batch) -> dict:
        losses = loss(batch)
        (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
        for params, optim in ((critic_params, critic_optim), (actor_params, actor_optim)):
            torch.nn.utils.clip_grad_norm_(params, cfg.train.max_grad_norm)
            optim.step()
            optim.zero_grad()
        if alpha_optim is not None:
            alpha_optim.step()
            alpha_optim.zero_grad()
        target_updater.step()
        return losses

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(make_collector):
        replay.extend(data.reshape(-1))
        metrics = {}
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            records = []
            for _ in range(updates_per_batch):  # estimators every pmic.interval, then MASAC on a shaped batch
                run.updates += 1
                records.append(update_step(replay, masac_step, mi_loss=mi_loss, mi_optim=mi_optim,
                                           pmic_cfg=cfg.pmic, update=run.updates))
            metrics = mean_metrics(records)
        run.end_batch(data, metrics)
    run.finish(pmic=cfg.pmic.enabled, num_qvalue_nets=cfg.masac.num_qvalue_nets)


if __name__ == "__main__":
    main()
