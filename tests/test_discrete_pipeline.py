"""A QMIX user's pipeline from TorchRL's stock parts plus the plugin, on VMAS's integer discrete actions.

What ``sota-implementations/multiagent/qmix_vdn.py`` builds (a shared Q-network, ``QValueModule``,
``EGreedyModule``, ``QMixer``, ``QMixerLoss`` on the team reward ``("next", "reward")``), with PMIC's
buffer, transform and losses pointed at the action as TorchRL stores it, and the reward key set once.
"""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential

from torchrl_pmic import MINE, CategoricalCLUB, DualMILoss, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic.entries import team_reward

N_AGENTS, NUM_ENVS, STEPS = 3, 8, 10


def test_qmix_pipeline_with_integer_actions_and_one_reward_key():
    pytest.importorskip("vmas")
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage
    from torchrl.envs import StepCounter, TransformedEnv
    from torchrl.envs.libs.vmas import VmasEnv
    from torchrl.modules import EGreedyModule, QValueModule, SafeSequential
    from torchrl.modules.models.multiagent import MultiAgentMLP, QMixer
    from torchrl.objectives import ValueEstimators
    from torchrl.objectives.multiagent.qmixer import QMixerLoss

    torch.manual_seed(0)
    env = VmasEnv("simple_spread", num_envs=NUM_ENVS, continuous_actions=False, n_agents=N_AGENTS, seed=0)
    env = TransformedEnv(env, StepCounter(5))
    obs_dim = env.observation_spec["agents", "observation"].shape[-1]
    n_actions = env.full_action_spec_unbatched["agents", "action"].space.n
    # QMIX from TorchRL's parts
    q_net = TensorDictModule(
        MultiAgentMLP(obs_dim, n_actions, N_AGENTS, centralized=False, share_params=True, num_cells=[16]),
        in_keys=[("agents", "observation")],
        out_keys=[("agents", "action_value")],
    )
    value = QValueModule(
        action_value_key=("agents", "action_value"),
        out_keys=[("agents", "action"), ("agents", "action_value"), ("agents", "chosen_action_value")],
        spec=env.full_action_spec_unbatched,
        action_space=None,
    )
    policy = SafeSequential(q_net, value)
    explore = TensorDictSequential(
        policy, EGreedyModule(env.full_action_spec_unbatched, action_key=("agents", "action"))
    )
    mixer = TensorDictModule(
        QMixer(env.observation_spec_unbatched["agents", "observation"].shape, 8, N_AGENTS, device="cpu"),
        in_keys=[("agents", "chosen_action_value"), ("agents", "observation")],
        out_keys=["chosen_action_value"],
    )
    qmix_loss = QMixerLoss(
        policy, mixer, delay_value=True, action_space=env.full_action_spec_unbatched["agents", "action"]
    )
    qmix_loss.set_keys(
        action_value=("agents", "action_value"),
        local_value=("agents", "chosen_action_value"),
        global_value="chosen_action_value",
        action=("agents", "action"),
    )
    qmix_loss.make_value_estimator(ValueEstimators.TD0, gamma=0.9)

    # PMIC: the action as TorchRL stores it (int64 indices), the team reward key given once
    keys = {"state": ("agents", "observation"), "action": ("agents", "action")}
    mine = MINE(N_AGENTS * obs_dim, N_AGENTS * n_actions)  # reads the joint action one-hot
    club = CategoricalCLUB(N_AGENTS * obs_dim, n_actions, n_agents=N_AGENTS)
    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(10_000),
        batch_size=32,
        positive_capacity=200,
        negative_capacity=200,
        reward_key=("next", "reward"),
    )
    transform = PMICRewardTransform(mine, club, state_key=keys["state"], action_key=keys["action"], warmup=0)
    rb.append_transform(transform)
    assert transform.reward_key == ("next", "reward")  # the buffer's key
    mi_loss = DualMILoss(mine, club)
    mi_loss.set_keys(**keys)
    frames = NUM_ENVS * STEPS
    collector = Collector(
        env, explore, frames_per_batch=frames, total_frames=2 * frames, auto_register_policy_transforms=False
    )
    for data in collector:
        assert not data["agents", "action"].is_floating_point()
        data.set(("next", "reward"), team_reward(data).unsqueeze(-1))  # the team reward QMixerLoss reads
        rb.extend(data)
        mi = mi_loss(TensorDict({"positive": rb.positive.sample(), "negative": rb.negative.sample()}, []))
        (mi["loss_mine"] + mi["loss_club"]).backward()
        batch = rb.sample()
        assert (batch["next", "pmic_reward"] != 0).any()
        loss = qmix_loss(batch)["loss"]
        assert torch.isfinite(loss)
        loss.backward()
    collector.shutdown()
