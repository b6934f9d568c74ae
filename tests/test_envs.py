"""torchrl_pmic.envs: the key contract every environment keeps."""

import pytest
import torch
from torchrl.envs import check_env_specs

from torchrl_pmic.envs import ENVS, make_env

pytest.importorskip("vmas")


@pytest.mark.parametrize(
    "name, num_envs", [("vmas_simple_spread", 4), ("mpe2_simple_spread", 1), ("mpe2_simple_spread", 2)]
)
def test_group_keys_specs_and_truncation(name, num_envs):
    if name.startswith("mpe2"):
        pytest.importorskip("mpe2")
    env = make_env(name, num_envs=num_envs, n_agents=3, max_steps=5)
    check_env_specs(env)
    rollout = env.rollout(12, break_when_any_done=False)
    batch = () if num_envs == 1 else (num_envs,)
    for key in ("observation", "action"):
        assert rollout["agents", key].shape[: len(batch) + 2] == (*batch, 12, 3)
    assert rollout["next", "agents", "reward"].shape == (*batch, 12, 3, 1)
    for flag in ("done", "terminated", "truncated"):
        group = rollout["next", "agents", flag]
        assert group.shape == (*batch, 12, 3, 1)
        assert torch.equal(group, rollout["next", flag].unsqueeze(-2).expand_as(group))
    # the time limit is a truncation, never a termination: TD targets bootstrap through it
    done_at = rollout["next", "done"].squeeze(-1)
    assert done_at[..., 4].all() and done_at[..., 9].all()
    assert not rollout["next", "terminated"].any()


def test_unknown_env_is_refused_with_the_known_names():
    with pytest.raises(ValueError, match="known: .*vmas_simple_spread"):
        make_env("no_such_env")
    assert {"vmas_simple_spread", "mpe2_simple_spread"} <= set(ENVS)


def _place(env, agents, landmarks):
    """Puts every VMAS env's agents and landmarks at the given positions, at rest."""
    world = env.base_env._env.world
    for entity, xy in zip(list(world.agents) + list(world.landmarks), agents + landmarks):
        entity.set_pos(torch.tensor(xy, dtype=torch.float32).expand(env.batch_size[0], 2), batch_index=None)
        entity.set_vel(torch.zeros(env.batch_size[0], 2), batch_index=None)


def test_cooperative_navigation_pays_the_papers_reward():
    env = make_env("cooperative_navigation", num_envs=2, n_agents=3, max_steps=25)
    check_env_specs(env)
    scenario = env.base_env._env.scenario
    landmarks = [[-0.6, 0.0], [0.0, 0.6], [0.6, 0.0]]
    # every landmark covered, nobody touching: +1
    _place(env, agents=landmarks, landmarks=landmarks)
    torch.testing.assert_close(scenario.reward(scenario.world.agents[0]), torch.ones(2))
    # agents 0 and 1 on the same spot (one colliding pair), agent 2 on landmark 2:
    # landmark 0 at distance 0, landmark 1 at distance sqrt(0.6^2 + 0.6^2) from the pair, not all occupied
    _place(env, agents=[[-0.6, 0.0], [-0.6, 0.0], [0.6, 0.0]], landmarks=landmarks)
    nearest_to_1 = min(0.6 * 2**0.5, (0.6**2 + 0.6**2) ** 0.5)
    expected = -(0.0 + nearest_to_1 + 0.0) - 1.0
    torch.testing.assert_close(scenario.reward(scenario.world.agents[0]), torch.full((2,), expected))
    # every agent gets the same team reward, and the env reports it under ("agents", "reward")
    rollout = env.rollout(3)
    reward = rollout["next", "agents", "reward"]
    assert torch.equal(reward, reward[..., :1, :].expand_as(reward))


@pytest.mark.parametrize("n_predators", [3, 6, 12, 24])
def test_predator_prey_specs_for_every_team_size(n_predators):
    env = make_env("predator_prey", num_envs=2, n_agents=n_predators, max_steps=25)
    check_env_specs(env)
    assert env.full_action_spec["agents", "action"].shape == (2, n_predators, 2)  # no action for the prey
    assert env.group_map == {"agents": [f"agent_{i}" for i in range(n_predators)]}


def _predator_prey(n=3, num_envs=2):
    env = make_env("predator_prey", num_envs=num_envs, n_agents=n, max_steps=25)
    return env, env.base_env._env.scenario, env.base_env._env


def _set(entity, xy, num_envs=2):
    entity.set_pos(torch.tensor(xy, dtype=torch.float32).expand(num_envs, 2), batch_index=None)
    entity.set_vel(torch.zeros(num_envs, 2), batch_index=None)


def test_predator_prey_reward_is_ten_per_contact_for_the_whole_team():
    env, scenario, _ = _predator_prey()
    predators, prey = scenario.predators, scenario.prey
    for landmark, xy in zip(scenario.world.landmarks, ([5.0, 5.0], [-5.0, 5.0])):
        _set(landmark, xy)
    _set(prey, [0.0, 0.0])
    for predator, xy in zip(predators, ([0.1, 0.0], [0.0, 0.1], [0.9, 0.9])):  # two touch (0.075 + 0.05)
        _set(predator, xy)
    rewards = [scenario.reward(p) for p in predators]
    for reward in rewards:
        torch.testing.assert_close(reward, torch.full((2,), 20.0))
    _set(predators[1], [0.0, 0.5])
    torch.testing.assert_close(scenario.reward(predators[0]), torch.full((2,), 10.0))


def test_predator_prey_masks_entities_beyond_the_view_radius():
    env, scenario, _ = _predator_prey()
    predators, prey = scenario.predators, scenario.prey
    for landmark, xy in zip(scenario.world.landmarks, ([0.0, 0.2], [0.0, -0.3])):  # one seen, one not
        _set(landmark, xy)
    _set(predators[0], [0.0, 0.0])
    _set(predators[1], [0.24, 0.0])  # seen
    _set(predators[2], [0.26, 0.0])  # not seen
    _set(prey, [-0.5, 0.0])  # not seen
    obs = scenario.observation(predators[0])[0]
    # [vel 2, pos 2, landmark 0 (2 + flag), landmark 1, predator 1, predator 2, prey offset 2, prey vel 2, flag]
    landmark0, landmark1 = obs[4:7], obs[7:10]
    other1, other2 = obs[10:13], obs[13:16]
    prey_part = obs[16:21]
    torch.testing.assert_close(landmark0, torch.tensor([0.0, 0.2, 1.0]))
    assert torch.equal(landmark1, torch.zeros(3))
    torch.testing.assert_close(other1, torch.tensor([0.24, 0.0, 1.0]))
    assert torch.equal(other2, torch.zeros(3)) and torch.equal(prey_part, torch.zeros(5))


def test_the_prey_ignores_the_actions():
    _, scenario, vmas_env = _predator_prey()
    positions = {}
    for label, action in (("still", 0.0), ("pushing", 1.0)):
        for entity, xy in zip(scenario.world.landmarks, ([5.0, 5.0], [-5.0, 5.0])):
            _set(entity, xy)
        _set(scenario.prey, [0.0, 0.0])
        for predator, xy in zip(scenario.predators, ([0.6, 0.0], [-0.6, 0.0], [0.0, 0.7])):  # far: no contact
            _set(predator, xy)
        vmas_env.step([torch.full((2, 2), action) for _ in scenario.predators])
        positions[label] = scenario.prey.state.pos.clone()
    torch.testing.assert_close(positions["still"], positions["pushing"])
    assert not torch.equal(positions["still"], torch.zeros(2, 2))  # it did move: it flees on its own


@pytest.mark.parametrize("name, n_agents, joints", [("halfcheetah_2x3", 2, 3), ("halfcheetah_6x1", 6, 1)])
def test_mamujoco_halfcheetah_with_agent_obsk_0(name, n_agents, joints):
    pytest.importorskip("gymnasium_robotics")
    from gymnasium_robotics import mamujoco_v1

    env = make_env(name, num_envs=1, n_agents=n_agents, max_steps=1000)
    check_env_specs(env)
    raw = mamujoco_v1.parallel_env("HalfCheetah", name.split("_")[1], agent_obsk=0)
    per_agent = raw.observation_space(raw.possible_agents[0]).shape[0]
    rollout = env.rollout(4)
    assert rollout["agents", "observation"].shape == (4, n_agents, per_agent)
    # agent_obsk=0: an agent sees its own joints (position and velocity) plus the same
    # global categories for every agent, less than the whole 17-dim state
    assert per_agent - 2 * joints == 5 and per_agent < 17
    assert rollout["state"].shape == (4, 17)
    assert rollout["agents", "observation"].dtype == rollout["state"].dtype == torch.float32
    assert rollout["agents", "action"].shape == (4, n_agents, joints)
    assert rollout["next", "agents", "done"].shape == (4, n_agents, 1)
    with pytest.raises(ValueError, match="n_agents=3"):
        make_env(name, num_envs=1, n_agents=3)
