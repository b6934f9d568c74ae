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

import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import RewardSum
from torchrl.modules import AdditiveGaussianModule, ProbabilisticActor, TanhDelta, ValueOperator
from torchrl.modules.models.multiagent import MultiAgentMLP
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators
from tqdm import tqdm

from torchrl_pmic import CLUB, MINE, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic import experiment
from torchrl_pmic.config import check_config, register_configs
from torchrl_pmic.envs import episode_metrics, make_env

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
    exploration = AdditiveGaussianModule(
        spec=env.full_action_spec_unbatched, action_key=ACTION, device=cfg.device,
        sigma_init=cfg.exploration.sigma_init, sigma_end=cfg.exploration.sigma_end,
        annealing_num_steps=cfg.exploration.annealing_frames,
    )
    policy_explore = TensorDictSequential(policy, exploration)
    critic_net = MultiAgentMLP(obs_dim + action_dim, 1, n_agents, centralized=True, share_params=True, **mlp)
    critic = ValueOperator(critic_net, in_keys=[OBSERVATION, ACTION], out_keys=[("agents", "state_action_value")])
    loss = DDPGLoss(actor_network=policy, value_network=critic, delay_actor=cfg.train.target_actor,
                    delay_value=True)
    loss.set_keys(state_action_value=("agents", "state_action_value"), reward=REWARD,
                  done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.train.gamma)
    return policy, policy_explore, loss


def build_replay_and_pmic(env, cfg):
    """The replay buffer and, with PMIC on, the estimators, their loss and the reward transform."""
    storage = LazyTensorStorage(cfg.train.replay_size, device=cfg.device)
    pmic = cfg.pmic
    if not pmic.enabled:
        return TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size), None
    # PMIC's s: the env's global state where it has one, else all observations
    state_key = "state" if "state" in env.observation_spec.keys() else OBSERVATION
    state_dim = env.observation_spec[state_key].shape[env.batch_dims:].numel()
    action_dim = env.full_action_spec[ACTION].shape[env.batch_dims:].numel()
    mine = MINE(state_dim, action_dim, hidden_dim=pmic.mine.hidden, embed_dim=pmic.mine.hidden,
                bound=pmic.mine.bound, marginals=pmic.mine.marginals)
    club = CLUB(state_dim, action_dim, hidden_dim=pmic.club.hidden)
    if pmic.dual_buffer:
        replay = DualProgressiveReplayBuffer(
            storage=storage, batch_size=cfg.train.batch_size,
            positive_capacity=pmic.positive_capacity, negative_capacity=pmic.negative_capacity,
            window=pmic.window, segment_length=pmic.segment_length,
            reward_key=("next", *REWARD), done_key=("next", "done"),
            positive_batch_size=pmic.batch_size, negative_batch_size=pmic.batch_size,
            estimator_keys=[state_key, ACTION],
        )
    else:  # "w/o Du-PCB": one ordinary buffer feeds both estimators
        replay = TensorDictReplayBuffer(storage=storage, batch_size=cfg.train.batch_size)
    transform = PMICRewardTransform(mine, club, alpha=pmic.alpha, beta=pmic.beta, state_key=state_key,
                                    action_key=ACTION, reward_key=("next", *REWARD), warmup=pmic.warmup)
    replay.append_transform(transform)
    mi_loss = DualMILoss(mine, club)
    mi_loss.set_keys(state=state_key, action=ACTION)
    return replay, mi_loss


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg) -> None:
    try:
        check_config(cfg)
    except ValueError as err:
        raise SystemExit(f"error: {err}")
    torch.manual_seed(cfg.seed)
    run_dir = Path(HydraConfig.get().runtime.output_dir)

    # ---- environments: training (vectorised) and evaluation (one episode per env)
    env_kwargs = dict(n_agents=cfg.env.n_agents, max_steps=cfg.env.max_steps, device=cfg.device, **cfg.env.kwargs)
    env = make_env(cfg.env.name, num_envs=cfg.env.num_envs, seed=cfg.seed, **env_kwargs)
    env.append_transform(RewardSum(in_keys=[REWARD], out_keys=[("agents", "episode_reward")]))
    eval_env = make_env(cfg.env.name, num_envs=cfg.eval.episodes, seed=cfg.seed + 10_000, **env_kwargs)

    # ---- MADDPG, the replay buffer and PMIC
    policy, policy_explore, loss = build_maddpg(env, cfg)
    actor_params = list(loss.actor_network_params.values(True, True))
    critic_params = list(loss.value_network_params.values(True, True))
    actor_optim = torch.optim.Adam(actor_params, lr=cfg.train.actor_lr)
    critic_optim = torch.optim.Adam(critic_params, lr=cfg.train.critic_lr)
    target_updater = SoftUpdate(loss, tau=cfg.train.tau)
    replay, mi_loss = build_replay_and_pmic(env, cfg)
    experiment.compact_storage_checkpoints(replay)  # checkpoints hold the filled part only
    mi_optim = torch.optim.Adam(mi_loss.parameters(), lr=cfg.pmic.lr) if mi_loss is not None else None

    def make_collector():
        # Built anew after every checkpoint (its first reset draws from the RNG state that
        # the checkpoint saved), so a resumed run collects exactly what the original did.
        return Collector(env, policy_explore, frames_per_batch=cfg.collector.frames_per_batch,
                         total_frames=-1, device=cfg.device, auto_register_policy_transforms=False)

    # ---- counters, or the state of the run we resume
    frames = updates = 0
    train_seconds = 0.0
    eval_history: list[list[float]] = []
    random_return = None
    logger_state = None
    if cfg.resume:
        state = experiment.load_checkpoint(cfg.resume, replay)
        run_dir = Path(state["run_dir"])
        policy_explore.load_state_dict(state["policy"])
        loss.load_state_dict(state["loss"])
        actor_optim.load_state_dict(state["actor_optim"])
        critic_optim.load_state_dict(state["critic_optim"])
        if mi_loss is not None:
            mi_loss.load_state_dict(state["mi_loss"])
            mi_optim.load_state_dict(state["mi_optim"])
        frames, updates, train_seconds = state["frames"], state["updates"], state["train_seconds"]
        eval_history, random_return, logger_state = state["eval_history"], state["random_return"], state["logger"]
        experiment.restore_rng(state["rng"])
    logger = experiment.make_logger(cfg.logger.backend, run_dir, "maddpg_pmic", project=cfg.logger.project,
                                    mode=cfg.logger.mode, state=logger_state)
    if logger is not None and logger_state is None:
        logger.log_hparams(experiment.flat_hparams(OmegaConf.to_container(cfg, resolve=True)))

    def log(values: dict, step: int) -> None:
        if logger is not None:
            for name, value in values.items():
                logger.log_scalar(name, float(value), step=step)

    final_eval = {}  # the last evaluation's env metrics (Wildlife Rescue: joint-behaviour fractions)

    def evaluate_now() -> None:
        result = experiment.evaluate_episodes(eval_env, policy, cfg.env.max_steps, reward_key=("next", *REWARD),
                                              metrics=episode_metrics(cfg.env.name))
        eval_history.append([frames, result["return"]])
        log({f"eval/{name}": value for name, value in result.items() if value == value}, frames)
        final_eval.clear()
        final_eval.update({name: value for name, value in result.items() if name != "return"})

    def save_checkpoint() -> None:
        state = {
            "run_dir": str(run_dir), "frames": frames, "updates": updates, "train_seconds": train_seconds,
            "policy": policy_explore.state_dict(), "loss": loss.state_dict(),
            "actor_optim": actor_optim.state_dict(), "critic_optim": critic_optim.state_dict(),
            "mi_loss": mi_loss.state_dict() if mi_loss is not None else None,
            "mi_optim": mi_optim.state_dict() if mi_optim is not None else None,
            "eval_history": eval_history, "random_return": random_return,
            "logger": logger.state_dict() if logger is not None else None, "rng": experiment.capture_rng(),
        }
        experiment.save_checkpoint(run_dir / "checkpoints", frames, state, replay, keep=cfg.checkpoint.keep)

    if random_return is None:
        random_return = experiment.evaluate(eval_env, None, cfg.env.max_steps, reward_key=("next", *REWARD))
        log({"eval/random_return": random_return}, 0)
        if cfg.eval.interval_frames:
            evaluate_now()

    def estimator_step() -> dict:
        """One MINE step on D+ and one CLUB step on D- (on D itself without Du-PCB)."""
        dual = cfg.pmic.dual_buffer
        positive, negative = (replay.positive, replay.negative) if dual else (replay, replay)
        out = {}
        if cfg.pmic.alpha > 0 and len(positive) >= 2:
            out.update(mi_loss.mine_loss(positive.sample()))
        if cfg.pmic.beta > 0 and len(negative) >= 2:
            out.update(mi_loss.club_loss(negative.sample()))
        if out:
            sum(value for key, value in out.items() if key.startswith("loss_")).backward()
            mi_optim.step()
            mi_optim.zero_grad()
        return {key: value.detach() for key, value in out.items()}

    def maddpg_step(batch) -> dict:
        losses = loss(batch)
        # DDPGLoss detaches the critic inside the actor loss: one backward serves both
        (losses["loss_actor"] + losses["loss_value"]).backward()
        for params, optim in ((critic_params, critic_optim), (actor_params, actor_optim)):
            torch.nn.utils.clip_grad_norm_(params, cfg.train.max_grad_norm)
            optim.step()
            optim.zero_grad()
        target_updater.step()
        return losses

    # ---- training
    updates_per_batch = cfg.collector.frames_per_batch // cfg.train.frames_per_update
    bar = tqdm(total=cfg.total_frames, initial=frames, unit="frames", disable=not cfg.progress, dynamic_ncols=True)
    collector = make_collector()
    batches = iter(collector)
    while frames < cfg.total_frames:
        start = time.perf_counter()
        data = next(batches)
        frames += data.numel()
        experiment.anneal_noise(policy_explore[-1], data.numel())  # = .step(frames), without its per-frame loop
        replay.extend(data.reshape(-1))  # flat; D+/D- tell episodes apart by ("collector", "traj_ids")
        metrics = {}
        if frames >= cfg.train.warmup_frames and len(replay) >= cfg.train.batch_size:
            records = []
            for _ in range(updates_per_batch):
                updates += 1
                record = {}
                if mi_loss is not None and updates % cfg.pmic.interval == 0:
                    record.update(estimator_step())
                batch = replay.sample()
                record.update(maddpg_step(batch).detach())
                if mi_loss is not None:
                    record["pmic_bonus"] = batch["next", "pmic_reward"].mean().detach()
                records.append({key: float(value) for key, value in record.items() if value.numel() == 1})
            metrics = {f"train/{key}": sum(r[key] for r in records if key in r) / sum(key in r for r in records)
                       for key in {key for r in records for key in r}}
        train_seconds += time.perf_counter() - start

        done = data["next", "done"].squeeze(-1)
        if done.any():
            episode_reward = data["next", "agents", "episode_reward"]
            metrics["train/return"] = episode_reward.reshape(*done.shape, -1).mean(-1)[done].mean()
        if isinstance(replay, DualProgressiveReplayBuffer):
            stats = replay.routing_stats()
            metrics.update({f"pmic/{key}": value for key, value in stats.items() if value == value})
        metrics["perf/fps"] = frames / max(train_seconds, 1e-9)
        log(metrics, frames)
        bar.update(data.numel())
        postfix = {"fps": f"{metrics['perf/fps']:.0f}"}
        if "train/return" in metrics:
            postfix["return"] = f"{float(metrics['train/return']):.1f}"
        if eval_history:
            postfix["eval"] = f"{eval_history[-1][1]:.1f}"
        bar.set_postfix(postfix)

        last = frames >= cfg.total_frames
        batch_frames = cfg.collector.frames_per_batch
        if cfg.eval.interval_frames and (last or frames % cfg.eval.interval_frames < batch_frames):
            evaluate_now()
        due = last or (cfg.checkpoint.interval_frames and frames % cfg.checkpoint.interval_frames < batch_frames)
        if cfg.checkpoint.enabled and due:
            save_checkpoint()
            if not last:
                collector.shutdown()
                collector = make_collector()
                batches = iter(collector)
    bar.close()
    collector.shutdown()

    # ---- the curve and the summary
    if eval_history:
        experiment.plot_learning_curve(
            [f for f, _ in eval_history], [r for _, r in eval_history], run_dir / "learning_curve.png",
            title=f"{'PMIC-MADDPG' if cfg.pmic.enabled else 'MADDPG'} on {cfg.env.name}", baseline=random_return)
    summary = {
        "frames": frames, "train_seconds": round(train_seconds, 3), "fps": round(frames / max(train_seconds, 1e-9), 1),
        "final_eval_return": eval_history[-1][1] if eval_history else None,
        "best_eval_return": max(r for _, r in eval_history) if eval_history else None,
        "random_return": random_return, "pmic": cfg.pmic.enabled, "env": cfg.env.name, "run_dir": str(run_dir),
        **{f"final_eval_{name}": round(value, 4) for name, value in final_eval.items()},
    }
    experiment.write_json(run_dir / "summary.json", summary)
    if logger is not None and hasattr(logger.experiment, "finish"):
        logger.experiment.finish()  # wandb
    print("summary: " + " ".join(f"{key}={value}" for key, value in summary.items()))


if __name__ == "__main__":
    main()
