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

Everything but the algorithm (configs, logs, evaluation, checkpoints, resume, the
curve and the summary) is the MADDPG example's: ``conf/qmix_pmic.yaml`` uses its
``env/`` and ``logger/`` groups; the run is kept by :class:`torchrl_pmic.training.Run`.
"""
from __future__ import annotations

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import Categorical
from torchrl.modules import EGreedyModule, QValueModule, SafeSequential
from torchrl.modules.models.multiagent import MultiAgentMLP, QMixer, VDNMixer
from torchrl.objectives import SoftUpdate, ValueEstimators
from torchrl.objectives.multiagent.qmixer import QMixerLoss

from torchrl_pmic import experiment
from torchrl_pmic.config import check_config, register_configs
from torchrl_pmic.recipe import build_replay_and_pmic, state_key_of, update_step
from torchrl_pmic.training import Run, make_envs, mean_metrics, set_threads

register_configs()

OBSERVATION, ACTION, ONE_HOT = ("agents", "observation"), ("agents", "action"), ("agents", "action_one_hot")
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


class OneHotAction(nn.Module):
    """The joint action as float one-hots, ``[..., n_agents, n_actions]``: what the estimators read."""

    def __init__(self, n_actions: int):
        super().__init__()
        self.n_actions = n_actions

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        return nn.functional.one_hot(action.long(), self.n_actions).float()


def build_qmix(env, cfg):
    """The greedy Q policy, its epsilon-greedy version (which also writes the one-hot action), the loss."""
    action_spec = env.full_action_spec_unbatched[ACTION]
    n_actions = action_spec.space.n
    mask = ("agents", "action_mask") if ("agents", "action_mask") in env.observation_spec.keys(True) else None
    cells = list(cfg.model.cells) if cfg.model.cells else [cfg.model.hidden] * cfg.model.depth
    q_net = MultiAgentMLP(env.observation_spec[OBSERVATION].shape[-1], n_actions, cfg.env.n_agents,
                          centralized=False, share_params=True, num_cells=cells,
                          activation_class=ACTIVATIONS[cfg.model.activation], device=cfg.device)
    policy = SafeSequential(
        TensorDictModule(q_net, in_keys=[OBSERVATION], out_keys=[("agents", "action_value")]),
        QValueModule(action_value_key=("agents", "action_value"), action_mask_key=mask,
                     out_keys=[ACTION, ("agents", "action_value"), ("agents", "chosen_action_value")],
                     spec=env.full_action_spec_unbatched, action_space=None),
    )
    explore = EGreedyModule(env.full_action_spec_unbatched, eps_init=cfg.qmix.eps_init, eps_end=cfg.qmix.eps_end,
                            annealing_num_steps=cfg.qmix.eps_annealing_frames, action_key=ACTION,
                            action_mask_key=mask, device=cfg.device)
    one_hot = TensorDictModule(OneHotAction(n_actions), in_keys=[ACTION], out_keys=[ONE_HOT])
    policy_explore = TensorDictSequential(policy, explore, one_hot)

    state_key = state_key_of(env)
    if cfg.qmix.mixer == "qmix":
        mixer = TensorDictModule(
            QMixer(state_shape=env.observation_spec_unbatched[state_key].shape,
                   mixing_embed_dim=cfg.qmix.mixing_embed_dim, n_agents=cfg.env.n_agents, device=cfg.device),
            in_keys=[("agents", "chosen_action_value"), state_key], out_keys=["chosen_action_value"])
    else:
        mixer = TensorDictModule(VDNMixer(n_agents=cfg.env.n_agents, device=cfg.device),
                                 in_keys=[("agents", "chosen_action_value")], out_keys=["chosen_action_value"])
    loss = QMixerLoss(policy, mixer, delay_value=True, action_space=action_spec)
    loss.set_keys(action_value=("agents", "action_value"), local_value=("agents", "chosen_action_value"),
                  global_value="chosen_action_value", action=ACTION)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return policy, policy_explore, loss, n_actions


def with_team_reward(data):
    """``("next", "reward")``: the agents' mean reward, the team reward QMIX's loss reads."""
    data.set(("next", "reward"), data.get(("next", "agents", "reward")).mean(-2))
    return data


@hydra.main(version_base="1.3", config_path="../conf", config_name="qmix_pmic")
def main(cfg) -> None:
    set_threads(cfg)
    try:
        check_config(cfg, HydraConfig.get().overrides.task)
        env, eval_env = make_envs(cfg, continuous_actions=False)
    except (ValueError, RuntimeError) as err:
        raise SystemExit(f"error: {err}")
    except TypeError as err:  # a factory without a discrete variant (MA-MuJoCo)
        raise SystemExit(f"error: env={cfg.env.name} has no discrete-action variant, which QMIX needs ({err})")
    if not isinstance(env.full_action_spec[ACTION], Categorical):
        raise SystemExit(f"error: env={cfg.env.name} has {type(env.full_action_spec[ACTION]).__name__} actions; "
                         f"QMIX needs Categorical (discrete) ones")
    torch.manual_seed(cfg.seed)

    # ---- QMIX, the replay buffer and PMIC
    policy, policy_explore, loss, n_actions = build_qmix(env, cfg)
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.qmix.lr, fused=True)
    target_updater = SoftUpdate(loss, tau=cfg.train.tau)
    replay, mi_loss = build_replay_and_pmic(env, cfg, action_key=ONE_HOT, reward_key=("next", "reward"),
                                            action_sizes=[n_actions] * cfg.env.n_agents)
    experiment.compact_storage_checkpoints(replay)
    mi_optim = torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr, fused=True) if mi_loss is not None else None

    run = Run(cfg, HydraConfig.get().runtime.output_dir, name="qmix_pmic",
              stateful={"policy": policy_explore, "loss": loss, "optim": optim,
                        "mi_loss": mi_loss, "mi_optim": mi_optim},
              replay=replay, eval_env=eval_env, eval_policy=policy,
              title=f"{'PMIC-' if cfg.pmic.enabled else ''}{cfg.qmix.mixer.upper()} on {cfg.env.name}")

    def make_collector():  # Run.batches builds it anew after every checkpoint, for an exact resume
        return Collector(env, policy_explore, frames_per_batch=cfg.collector.frames_per_batch,
                         total_frames=-1, device=cfg.device, auto_register_policy_transforms=False)

    def qmix_step(batch) -> dict:
        losses = loss(batch)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.train.max_grad_norm)
        optim.step()
        optim.zero_grad()
        target_updater.step()
        return losses

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    for data in run.batches(make_collector):
        data = with_team_reward(data)
        experiment.anneal_noise(policy_explore[1], data.numel())
        replay.extend(data.reshape(-1))
        metrics = {"train/epsilon": float(policy_explore[1].eps)}
        if run.frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            records = []
            for _ in range(updates_per_batch):  # estimators every pmic.interval, then QMIX on a shaped batch
                run.updates += 1
                records.append(update_step(replay, qmix_step, mi_loss=mi_loss, mi_optim=mi_optim,
                                           pmic_cfg=cfg.pmic, update=run.updates))
            metrics.update(mean_metrics(records))
        run.end_batch(data, metrics)
    run.finish(pmic=cfg.pmic.enabled, mixer=cfg.qmix.mixer)


if __name__ == "__main__":
    main()
