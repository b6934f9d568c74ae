"""Smoke test: VMAS simple_spread + TorchRL collector + MADDPG (DDPGLoss, centralised
critic) + DualProgressiveReplayBuffer + PMICRewardTransform + DualMILoss."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage
from torchrl.envs import check_env_specs
from torchrl.modules import AdditiveGaussianModule, ProbabilisticActor, TanhDelta, ValueOperator
from torchrl.modules.models.multiagent import MultiAgentMLP
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from torchrl_pmic import CLUB, MINE, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic.envs import make_env

vmas = pytest.importorskip("vmas")

N_AGENTS, NUM_ENVS, MAX_STEPS = 3, 8, 10
GROUP_KEYS = {"state_key": ("agents", "observation"), "action_key": ("agents", "action")}


def make_vmas(num_envs=NUM_ENVS):
    # group-level done flags beside the per-agent rewards, which DDPGLoss reads
    return make_env("vmas_simple_spread", num_envs=num_envs, n_agents=N_AGENTS, max_steps=MAX_STEPS)


def test_maddpg_with_pmic_runs_two_iterations():
    torch.manual_seed(0)
    env = make_vmas()
    obs_dim = env.observation_spec["agents", "observation"].shape[-1]
    act_spec = env.full_action_spec_unbatched["agents", "action"]
    act_dim = act_spec.shape[-1]
    actor = TensorDictModule(
        MultiAgentMLP(obs_dim, act_dim, N_AGENTS, centralized=False, share_params=False, depth=2, num_cells=64),
        in_keys=[("agents", "observation")],
        out_keys=[("agents", "param")],
    )
    policy = ProbabilisticActor(
        actor,
        spec=env.full_action_spec_unbatched,
        in_keys=[("agents", "param")],
        out_keys=[("agents", "action")],
        distribution_class=TanhDelta,
        distribution_kwargs={"low": act_spec.space.low, "high": act_spec.space.high},
        return_log_prob=False,
    )
    explore = TensorDictSequential(
        policy, AdditiveGaussianModule(spec=env.full_action_spec_unbatched, action_key=("agents", "action"))
    )
    critic = ValueOperator(
        MultiAgentMLP(obs_dim + act_dim, 1, N_AGENTS, centralized=True, share_params=True, depth=2, num_cells=64),
        in_keys=[("agents", "observation"), ("agents", "action")],
        out_keys=[("agents", "state_action_value")],
    )
    loss = DDPGLoss(policy, critic, delay_value=True)
    loss.set_keys(
        state_action_value=("agents", "state_action_value"),
        reward=("agents", "reward"),
        done=("agents", "done"),
        terminated=("agents", "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.95)
    updater = SoftUpdate(loss, tau=0.001)
    optim = torch.optim.Adam(loss.parameters(), lr=1e-3)

    mine, club = MINE(N_AGENTS * obs_dim, N_AGENTS * act_dim), CLUB(N_AGENTS * obs_dim, N_AGENTS * act_dim)
    mi_loss = DualMILoss(mine, club)
    mi_loss.set_keys(state=("agents", "observation"), action=("agents", "action"))
    mi_optim = torch.optim.Adam(mi_loss.parameters(), lr=1e-3)
    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(10_000), batch_size=64, positive_capacity=100, negative_capacity=100
    )
    rb.append_transform(PMICRewardTransform(mine, club, warmup=0, **GROUP_KEYS))

    before = [p.detach().clone() for p in mi_loss.parameters()]
    frames_per_batch = NUM_ENVS * 2 * MAX_STEPS
    collector = Collector(
        env,
        explore,
        frames_per_batch=frames_per_batch,
        total_frames=2 * frames_per_batch,
        auto_register_policy_transforms=False,
    )
    for data in collector:
        rb.extend(data)
        mi = mi_loss(TensorDict({"positive": rb.positive.sample(), "negative": rb.negative.sample()}, []))
        (mi["loss_mine"] + mi["loss_club"]).backward()
        mi_optim.step()
        mi_optim.zero_grad()
        batch = rb.sample()
        assert batch["next", "pmic_reward"].abs().sum() > 0
        losses = loss(batch)
        (losses["loss_actor"] + losses["loss_value"]).backward()
        optim.step()
        optim.zero_grad()
        updater.step()
        for value in (*losses.values(), *mi.values()):
            assert torch.isfinite(value).all()
    collector.shutdown()
    assert len(rb) == 2 * frames_per_batch
    assert rb.routing_stats()["episodes_routed"] == 2 * 2 * NUM_ENVS
    assert all(not torch.equal(a, b) for a, b in zip(before, mi_loss.parameters()))


def test_transform_on_a_vmas_env_passes_check_env_specs():
    env = make_vmas()
    obs_dim = env.observation_spec["agents", "observation"].shape[-1]
    act_dim = env.full_action_spec_unbatched["agents", "action"].shape[-1]
    t = PMICRewardTransform(
        MINE(N_AGENTS * obs_dim, N_AGENTS * act_dim), CLUB(N_AGENTS * obs_dim, N_AGENTS * act_dim), **GROUP_KEYS
    )
    env = env.append_transform(t)
    check_env_specs(env)
    rollout = env.rollout(3)
    bonus = rollout["next", "pmic_reward"]
    assert bonus.shape == (NUM_ENVS, 3, 1) and (bonus != 0).all()
    terms = rollout["next", "pmic_reward_mine"] + rollout["next", "pmic_reward_club"]
    assert torch.equal(terms, bonus)  # the terms, written at collection time too, sum to the bonus
