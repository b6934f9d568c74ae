"""Wildlife Rescue: the paper's reward matrix cell by cell, the hold, the episode end, the outcome."""

import itertools

import pytest
import torch
from torchrl.envs import check_env_specs

from torchrl_pmic.envs import make_env

pytest.importorskip("vmas")

from torchrl_pmic.envs.wildlife_rescue import (  # noqa: E402
    BEHAVIOURS,
    NOTHING,
    OUTCOMES,
    REWARD_MATRIX,
    behaviour_fractions,
    joint_behaviour,
)

T = 60
PARKED = ([-0.9, 0.9], [0.9, 0.9])  # far from every animal


def _env(num_envs=2, **kwargs):
    env = make_env("wildlife_rescue", num_envs=num_envs, seed=0, **kwargs)
    return env, env.base_env._env.scenario


def _put(entity, xy, num_envs):
    entity.set_pos(torch.as_tensor(xy, dtype=torch.float32).expand(num_envs, 2).clone(), batch_index=None)
    entity.set_vel(torch.zeros(num_envs, 2), batch_index=None)


def play(env, scenario, arrivals: dict[int, dict[int, int]], steps: int = T):
    """Zero actions throughout; ``arrivals[step] = {agent: animal}`` puts the agent on the animal
    just before that step (steps count from 1). Returns the transitions, ``[envs, steps]``."""
    n = env.batch_size[0]
    td = env.reset()
    for agent, xy in zip(scenario.world.agents, PARKED):
        _put(agent, xy, n)
    out = []
    for step in range(1, steps + 1):
        for agent, animal in arrivals.get(step, {}).items():
            _put(scenario.world.agents[agent], scenario.world.landmarks[animal].state.pos, n)
        td.update(env.full_action_spec.zero())
        td = env.step(td)
        out.append(td.clone())
        td = env.step_mdp(td)
    return torch.stack(out, dim=1)


@pytest.mark.parametrize("continuous", [True, False])
def test_specs_keys_and_the_end_of_the_game(continuous):
    env, _ = _env(continuous_actions=continuous)
    check_env_specs(env)
    assert env.observation_spec["agents", "observation"].shape == (2, 2, 24)
    action = env.full_action_spec["agents", "action"]
    assert action.shape == ((2, 2, 2) if continuous else (2, 2))
    rollout = env.rollout(2 * T, break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    ends = [T - 1, 2 * T - 1]
    assert done[:, ends].all() and done.sum() == 2 * len(ends)
    # the game is over at T: a termination, so TD targets do not bootstrap through it
    assert rollout["next", "terminated"].squeeze(-1)[:, ends].all()
    assert torch.equal(rollout["next", "agents", "terminated"].squeeze(-1).any(-1), done)
    # a new episode starts empty-handed
    assert (rollout["agents", "observation"][:, T, :, 12:16].argmax(-1) == NOTHING).all()


def test_unknown_kwargs_and_a_third_agent_are_refused():
    with pytest.raises(ValueError, match="exactly 2 agents.*n_agents=3"):
        _env(n_agents=3)
    with pytest.raises(ValueError, match="reward_matrix must be 4x4"):
        _env(reward_matrix=[[1.0, 2.0], [3.0, 4.0]])
    with pytest.raises(ValueError, match="tiger_positon"):
        _env(tiger_positon=(0.0, 0.0))


@pytest.mark.parametrize("first, second", list(itertools.product(range(4), range(4))))
def test_every_cell_of_the_matrix_is_paid_exactly_at_the_end(first, second):
    """Agent 0 ends with ``first``, agent 1 with ``second`` (3: nothing); both arrive at step 5."""
    env, scenario = _env()
    arrivals = {5: {agent: animal for agent, animal in enumerate((first, second)) if animal != NOTHING}}
    steps = play(env, scenario, arrivals)
    reward = steps["next", "agents", "reward"].squeeze(-1)  # [envs, T, agents]
    assert torch.equal(reward[:, : T - 1], torch.zeros(2, T - 1, 2))
    assert torch.equal(reward[:, T - 1], torch.full((2, 2), REWARD_MATRIX[first][second]))
    caught = steps["next", "agents", "info", "caught"].squeeze(-1)[:, T - 1]
    assert torch.equal(caught, torch.tensor([[first, second]] * 2, dtype=torch.float32))


@pytest.mark.parametrize("animal", [0, 1, 2])
@pytest.mark.parametrize("delay, joined", [(0, True), (1, True), (8, True), (9, False), (20, False)])
def test_the_partner_can_join_for_hold_steps_after_the_first_catch(animal, delay, joined):
    env, scenario = _env()
    assert scenario.hold_steps == 8
    arrivals = {3: {0: animal}}
    arrivals.setdefault(3 + delay, {})[1] = animal
    steps = play(env, scenario, arrivals)
    second = animal if joined else NOTHING
    assert torch.equal(
        steps["next", "agents", "info", "caught"][:, -1, :, 0],
        torch.tensor([[animal, second]] * 2, dtype=torch.float32),
    )
    assert steps["next", "agents", "reward"][0, -1, 0].item() == REWARD_MATRIX[animal][second]


def test_after_the_window_the_partner_may_catch_another_animal():
    env, scenario = _env()
    steps = play(env, scenario, {3: {0: 2}, 20: {1: 2}, 30: {1: 1}})  # cat closed at 20; deer at 30
    assert steps["next", "agents", "info", "caught"][0, -1, :, 0].tolist() == [2.0, 1.0]
    assert steps["next", "agents", "reward"][0, -1, 0].item() == REWARD_MATRIX[2][1] == 6.0


def test_the_hold_time_is_a_scenario_parameter():
    env, scenario = _env(hold_steps=2)
    for delay, second in ((2, 1), (3, NOTHING)):
        steps = play(env, scenario, {3: {0: 1}, 3 + delay: {1: 1}})
        assert steps["next", "agents", "info", "caught"][0, -1, 1, 0].item() == second


def test_a_holder_stands_still_and_catches_nothing_else():
    env, scenario = _env()
    n = env.batch_size[0]
    td = env.reset()
    _put(scenario.world.agents[0], scenario.world.landmarks[2].state.pos, n)
    _put(scenario.world.agents[1], PARKED[1], n)
    positions = []
    for _ in range(10):
        td["agents", "action"] = torch.ones(n, 2, 2)  # full force: ignored once it holds the cat
        td = env.step_mdp(env.step(td))
        positions.append(scenario.world.agents[0].state.pos.clone())
    # it moved during the step that ended on the cat, then never again
    assert not torch.equal(positions[0], scenario.world.landmarks[2].state.pos)
    for position in positions[1:]:
        assert torch.equal(position, positions[0])
    assert scenario.caught[:, 0].tolist() == [2, 2]


def _drive(env, scenario, targets, steps=T):
    """A scripted joint policy: each agent heads at full force for its target animal (None: stays)."""
    td = env.reset()
    for _ in range(steps):
        actions = []
        for agent, target in zip(scenario.world.agents, targets):
            if target is None:
                actions.append(torch.zeros(env.batch_size[0], 2))
                continue
            offset = scenario.world.landmarks[target].state.pos - agent.state.pos
            actions.append(offset / offset.norm(dim=-1, keepdim=True).clamp_min(1e-6))
        td["agents", "action"] = torch.stack(actions, dim=1)
        td = env.step(td)
        last = td["next"]
        td = env.step_mdp(td)
    return last


@pytest.mark.parametrize(
    "targets, reward",
    [((0, 0), 11.0), ((1, 1), 7.0), ((2, 2), 5.0), ((0, None), -30.0), ((1, 2), 6.0), ((None, 1), -10.0)],
)
def test_scripted_joint_behaviours_earn_their_cell_by_moving(targets, reward):
    """Actions alone (no teleporting): heading for the animals from the random starts. At the
    former catch radius 0.12 no animal is within reach of the start or of the straight path to
    another; at the default 0.2 a few starts and paths are (docs/wildlife-rescue.md), so the
    exact cells are checked on the clean geometry."""
    env, scenario = _env(num_envs=16, catch_radius=0.12)
    last = _drive(env, scenario, targets)
    assert torch.equal(last["agents", "reward"], torch.full((16, 2, 1), reward))
    assert last["done"].all()


def test_the_observation_shows_holdings_and_what_can_still_be_caught():
    env, scenario = _env()
    steps = play(env, scenario, {3: {0: 0}}, steps=12)
    obs = steps["next", "agents", "observation"][0]  # [steps, agents, 24]
    # layout: pos 2, vel 2, animal offsets 6, partner offset 2, own holding 4, partner holding 4, can catch 3, time 1
    assert obs[2, 0, 12:16].tolist() == [1.0, 0.0, 0.0, 0.0]  # agent 0 holds the tiger from step 3
    assert obs[2, 1, 16:20].tolist() == [1.0, 0.0, 0.0, 0.0]  # and its partner sees it
    assert obs[2, 0, 20:23].tolist() == [0.0, 0.0, 0.0]  # a holder catches nothing more
    assert obs[2, 1, 20:23].tolist() == [1.0, 1.0, 1.0]  # the tiger waits for agent 1 until step 11
    assert obs[9, 1, 20:23].tolist() == [1.0, 1.0, 1.0]  # at step 10: can still join at step 11
    assert obs[10, 1, 20:23].tolist() == [0.0, 1.0, 1.0]  # at step 11: step 12 is too late
    torch.testing.assert_close(obs[:, 0, 23], 1.0 - torch.arange(1, 13) / T)


def test_joint_behaviour_and_the_fractions_of_ended_episodes():
    caught = torch.tensor([[0, 0], [1, 1], [2, 2], [3, 3], [0, 3], [1, 2], [2, 1], [3, 0]])
    assert joint_behaviour(caught).tolist() == [0, 1, 2, 3, 3, 3, 3, 3]
    assert joint_behaviour(caught.unsqueeze(-1).float()).tolist() == [0, 1, 2, 3, 3, 3, 3, 3]
    with pytest.raises(ValueError, match="last dimension"):
        joint_behaviour(torch.zeros(4, 3))
    env, scenario = _env(num_envs=4)
    steps = play(env, scenario, {5: {0: 1, 1: 1}}, steps=T)
    assert behaviour_fractions(steps) == {"tiger/tiger": 0.0, "deer/deer": 1.0, "cat/cat": 0.0, "other": 0.0}
    assert BEHAVIOURS == ("tiger/tiger", "deer/deer", "cat/cat", "other") and len(OUTCOMES) == 4


def test_the_reward_matrix_is_the_papers_table_as_printed():
    assert REWARD_MATRIX == (
        (11.0, -30.0, 0.0, -30.0),
        (-30.0, 7.0, 6.0, -30.0),
        (0.0, 6.0, 5.0, 0.0),
        (-30.0, -10.0, 0.0, 0.0),
    )
