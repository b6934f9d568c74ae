"""Wildlife Rescue, the PMIC paper's motivating example, as a VMAS scenario.

Two rescuers (group ``"agents"``) share a walled square with three animals: a tiger,
a deer and a cat. The team is paid once, at the end of the episode, from the paper's
reward matrix (appendix A, "The reward matrix of the rescue agents"), indexed by what
agent 0 (rows) and agent 1 (columns) ended the episode holding:

=============  =====  ====  ===  ==========
agent 0 \\ 1   tiger  deer  cat  on the road
=============  =====  ====  ===  ==========
tiger            11    -30    0     -30
deer            -30      7    6     -30
cat               0      6    5       0
on the road     -30    -10    0       0
=============  =====  ====  ===  ==========

The matrix is used as printed: it is not symmetric (agent 0 alone on the deer is
-30, agent 1 alone on the deer -10).

The paper fixes only the matrix, the hold time ``T_c = 8`` and the episode length
``T = 60``. The rules chosen here for everything else, so that the safe joint
behaviours (cat/cat, deer/deer) are easy to find, the best one (tiger/tiger) needs
both agents to commit, and mis-coordination is punished:

- **World.** The square ``[-1, 1]^2`` with walls. The agents start side by side near
  the bottom (``start_position``, spread ``start_spread``); the cat is the closest
  animal (``cat_position``, bottom left), the deer further (``deer_position``, right)
  and the tiger furthest (``tiger_position``, top), each moved by up to
  ``position_jitter`` per axis at every reset. Animals stand still; agents pass
  through each other and through the animals (no collisions). A random policy ends
  cat/cat in about 5 % of the episodes and almost never deer/deer or tiger/tiger.
- **Catching.** An agent holding nothing catches an animal when their centres are
  within ``catch_radius``; it then holds that animal until the episode ends and stands
  still (its actions are ignored). Its outcome is fixed: an agent catches at most one
  animal per episode.
- **The hold** (``hold_steps = T_c``). The first catch of an animal at step ``t``
  opens a window: the partner can still catch the same animal at steps ``t + 1`` to
  ``t + T_c`` (or at ``t`` itself, arriving together). After that the holder carries
  the animal away and the partner can no longer catch it, though it may catch another
  animal. If the partner never comes, the holder ends with the animal alone and the
  matrix pays that cell (alone on the tiger: -30).
- **The end.** The episode ends at ``T`` (``episode_length``, 60). That step pays the matrix
  cell to both agents; every other step pays 0. The end of the game is a termination
  (nothing follows it), so TD targets do not bootstrap through it.
- **Observation** (24 values per agent): own position and velocity; the offset to each
  animal; the offset to the partner; what the agent and its partner hold (one-hot over
  tiger, deer, cat, nothing each); whether it can catch each animal at the next step; the
  fraction of the episode left.
- **Outcome.** ``("next", "agents", "info", "caught")`` gives, at every step, the index
  of what each agent holds (0 tiger, 1 deer, 2 cat, 3 nothing); at the final step it
  is the episode's outcome. :func:`joint_behaviour` and :func:`behaviour_fractions`
  turn it into the paper's Fig. 1c categories.

Actions are continuous forces by default; ``continuous_actions=False`` (a kwarg of
:func:`torchrl_pmic.envs.make_env`) gives VMAS's five discrete moves, for QMIX.
"""

from __future__ import annotations

import torch
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import Color, ScenarioUtils

ANIMALS = ("tiger", "deer", "cat")
OUTCOMES = (*ANIMALS, "on the road")
NOTHING = 3
#: The paper's reward matrix: ``REWARD_MATRIX[outcome of agent 0][outcome of agent 1]``.
REWARD_MATRIX = (
    (11.0, -30.0, 0.0, -30.0),
    (-30.0, 7.0, 6.0, -30.0),
    (0.0, 6.0, 5.0, 0.0),
    (-30.0, -10.0, 0.0, 0.0),
)
#: The joint behaviours of the paper's Fig. 1c, in :func:`joint_behaviour`'s order.
BEHAVIOURS = ("tiger/tiger", "deer/deer", "cat/cat", "other")


def joint_behaviour(caught: torch.Tensor) -> torch.Tensor:
    """The joint behaviour of each episode: 0 tiger/tiger, 1 deer/deer, 2 cat/cat, 3 other.

    Args:
        caught (Tensor): the outcome indices, shape ``[..., 2]`` or ``[..., 2, 1]``
            (what ``("next", "agents", "info", "caught")`` holds), floating or integer.

    Examples:
        >>> joint_behaviour(torch.tensor([[0, 0], [2, 2], [1, 2], [3, 3]]))
        tensor([0, 2, 3, 3])
    """
    if caught.shape[-1] == 1:
        caught = caught.squeeze(-1)
    if caught.shape[-1] != 2:
        raise ValueError(
            f"joint_behaviour expects the two agents' outcomes on the last dimension, got shape {tuple(caught.shape)}."
        )
    caught = caught.long()
    same_animal = (caught[..., 0] == caught[..., 1]) & (caught[..., 0] != NOTHING)
    return torch.where(same_animal, caught[..., 0], torch.full_like(caught[..., 0], len(BEHAVIOURS) - 1))


def behaviour_fractions(rollout) -> dict[str, float]:
    """The fraction of the episodes in ``rollout`` that ended in each joint behaviour.

    Args:
        rollout (TensorDictBase): steps of Wildlife Rescue (any batch shape), with
            ``("next", "agents", "info", "caught")`` and ``("next", "done")``; only
            the steps where an episode ended are counted.

    Returns:
        dict: ``{"tiger/tiger": f, "deer/deer": f, "cat/cat": f, "other": f}``, summing
        to 1, or all NaN when no episode ended.

    Examples:
        >>> from torchrl_pmic.envs import make_env
        >>> env = make_env("wildlife_rescue", num_envs=4, max_steps=5)
        >>> fractions = behaviour_fractions(env.rollout(5))
        >>> sorted(fractions) == sorted(BEHAVIOURS), round(sum(fractions.values()), 6)
        (True, 1.0)
    """
    ended = rollout["next", "done"].squeeze(-1)
    outcomes = joint_behaviour(rollout["next", "agents", "info", "caught"][ended])
    counts = torch.bincount(outcomes, minlength=len(BEHAVIOURS)).double()
    return dict(zip(BEHAVIOURS, (counts / counts.sum()).tolist()))


class WildlifeRescue(BaseScenario):
    """VMAS scenario: two rescuers, a tiger, a deer and a cat, paid once from the paper's matrix.

    Scenario kwargs (every choice the paper leaves open, with its default):
        episode_length (int): ``T``; :func:`~torchrl_pmic.envs.make_env` sets it to its
            ``max_steps``, so the two never disagree. Default 60.
        hold_steps (int): ``T_c``, the steps the partner has to join a catch. Default 8.
        catch_radius (float): centre distance at which an agent catches an animal. Default 0.2,
            calibrated so that MADDPG learns the safe joint behaviours (the calibration: the
            repository's Wildlife Rescue page).
        start_position (tuple): the centre of the agents' start. Default ``(0.0, -0.8)``.
        start_spread (float): agents start uniform within this half-width per axis. Default 0.1.
        agent_force (float): VMAS ``u_multiplier``, the force of a full action. Default 2.0: heading
            straight at full force, an agent catches the cat about 5 steps after the start,
            the deer about 9 and the tiger about 15 (of 60).
        tiger_position, deer_position, cat_position (tuple): the animals' mean positions.
            Defaults ``(0.0, 0.45)``, ``(0.45, -0.35)``, ``(-0.3, -0.6)``. At the default catch
            radius the straight path from the start to the tiger passes within reach of the cat
            in about 16 % of the resets (where the jitter moves the cat right): heading straight
            there catches the cat instead, so the tiger needs a detour.
        position_jitter (float): uniform per-axis offset of each animal at reset. Default 0.1.
        reward_matrix (sequence): 4x4 team rewards, rows agent 0, columns agent 1, over
            tiger, deer, cat, nothing. Default :data:`REWARD_MATRIX`.
    """

    def make_world(self, batch_dim: int, device: torch.device, **kwargs):
        n_agents = kwargs.pop("n_agents", 2)
        if n_agents != 2:
            raise ValueError(
                f"Wildlife Rescue has exactly 2 agents (its reward matrix is 4x4), got n_agents={n_agents}."
            )
        self.episode_length = kwargs.pop("episode_length", 60)
        self.hold_steps = kwargs.pop("hold_steps", 8)
        self.catch_radius = kwargs.pop("catch_radius", 0.2)
        self.start_position = kwargs.pop("start_position", (0.0, -0.8))
        self.start_spread = kwargs.pop("start_spread", 0.1)
        self.agent_force = kwargs.pop("agent_force", 2.0)
        positions = {
            name: kwargs.pop(f"{name}_position", default)
            for name, default in zip(ANIMALS, ((0.0, 0.45), (0.45, -0.35), (-0.3, -0.6)))
        }
        self.position_jitter = kwargs.pop("position_jitter", 0.1)
        matrix = torch.as_tensor(kwargs.pop("reward_matrix", REWARD_MATRIX), dtype=torch.float32, device=device)
        ScenarioUtils.check_kwargs_consumed(kwargs, warn=False)
        if matrix.shape != (4, 4):
            raise ValueError(f"reward_matrix must be 4x4 (tiger, deer, cat, nothing), got shape {tuple(matrix.shape)}.")
        if self.episode_length < 1 or self.hold_steps < 0:
            raise ValueError(
                f"need episode_length >= 1 and hold_steps >= 0, got {self.episode_length} and {self.hold_steps}."
            )
        self.reward_matrix = matrix
        self.animal_positions = torch.tensor([positions[name] for name in ANIMALS], dtype=torch.float32, device=device)

        world = World(batch_dim=batch_dim, device=device, x_semidim=1.0, y_semidim=1.0)
        for i in range(n_agents):
            world.add_agent(
                Agent(
                    name=f"agent_{i}",
                    collide=False,
                    shape=Sphere(radius=0.05),
                    u_multiplier=self.agent_force,
                    color=(Color.BLUE, Color.ORANGE)[i],
                )
            )
        for name, color in zip(ANIMALS, (Color.RED, Color.YELLOW, Color.GREEN)):
            world.add_landmark(Landmark(name=name, collide=False, shape=Sphere(radius=0.06), color=color))
        self.t = torch.zeros(batch_dim, dtype=torch.long, device=device)
        self.caught = torch.full((batch_dim, n_agents), NOTHING, dtype=torch.long, device=device)
        self.first_catch = torch.full((batch_dim, len(ANIMALS)), -1, dtype=torch.long, device=device)
        return world

    # --- episode state -------------------------------------------------------------------
    def reset_world_at(self, env_index: int | None = None):
        index = slice(None) if env_index is None else env_index
        n = self.world.batch_dim if env_index is None else 1
        device = self.world.device
        self.t[index] = 0
        self.caught[index] = NOTHING
        self.first_catch[index] = -1
        start = torch.tensor(self.start_position, dtype=torch.float32, device=device)
        for agent in self.world.agents:
            offset = torch.empty(n, 2, device=device).uniform_(-self.start_spread, self.start_spread)
            agent.set_pos(start + offset, batch_index=env_index)
            agent.set_vel(torch.zeros(n, 2, device=device), batch_index=env_index)
        for animal, mean in zip(self.world.landmarks, self.animal_positions):
            offset = torch.empty(n, 2, device=device).uniform_(-self.position_jitter, self.position_jitter)
            animal.set_pos(mean + offset, batch_index=env_index)

    def catchable(self, step: torch.Tensor | None = None) -> torch.Tensor:
        """Which animals can be caught at ``step`` (default: the current one), ``[batch, 3]``:
        never caught, or caught at most ``hold_steps`` steps before."""
        step = self.t if step is None else step
        never = self.first_catch < 0
        waiting = (step.unsqueeze(-1) - self.first_catch) <= self.hold_steps
        return never | waiting

    def process_action(self, agent: Agent):
        # A holder stands still until the end: its action is ignored.
        holding = (self.caught[:, self.world.agents.index(agent)] != NOTHING).unsqueeze(-1)
        agent.action.u = torch.where(holding, torch.zeros_like(agent.action.u), agent.action.u)
        agent.state.vel = torch.where(holding, torch.zeros_like(agent.state.vel), agent.state.vel)

    def post_step(self):
        self.t += 1
        catchable = self.catchable()  # judged before this step's catches, so arriving together counts
        animals = torch.stack([animal.state.pos for animal in self.world.landmarks], dim=1)  # [B, 3, 2]
        new_catch = []
        for i, agent in enumerate(self.world.agents):
            distance = (animals - agent.state.pos.unsqueeze(1)).norm(dim=-1)  # [B, 3]
            reachable = (distance <= self.catch_radius) & catchable
            distance = distance.masked_fill(~reachable, float("inf"))
            nearest = distance.argmin(dim=-1)
            catches = reachable.any(dim=-1) & (self.caught[:, i] == NOTHING)
            self.caught[:, i] = torch.where(catches, nearest, self.caught[:, i])
            new_catch.append(torch.where(catches, nearest, torch.full_like(nearest, -1)))
        for animal in range(len(ANIMALS)):
            caught_now = torch.stack([c == animal for c in new_catch]).any(dim=0)
            opens = caught_now & (self.first_catch[:, animal] < 0)
            self.first_catch[:, animal] = torch.where(opens, self.t, self.first_catch[:, animal])

    # --- what the agents get -------------------------------------------------------------
    def reward(self, agent: Agent):
        if agent is self.world.agents[0]:  # one team reward per step, computed once
            cell = self.reward_matrix[self.caught[:, 0], self.caught[:, 1]]
            self.team_reward = torch.where(self.t >= self.episode_length, cell, torch.zeros_like(cell))
        return self.team_reward

    def observation(self, agent: Agent):
        i = self.world.agents.index(agent)
        partner = self.world.agents[1 - i]
        holding = self.caught[:, i] != NOTHING
        can_catch = self.catchable(self.t + 1) & ~holding.unsqueeze(-1)  # at the next step
        parts = [agent.state.pos, agent.state.vel]
        parts += [animal.state.pos - agent.state.pos for animal in self.world.landmarks]
        parts += [
            partner.state.pos - agent.state.pos,
            torch.nn.functional.one_hot(self.caught[:, i], len(OUTCOMES)).float(),
            torch.nn.functional.one_hot(self.caught[:, 1 - i], len(OUTCOMES)).float(),
            can_catch.float(),
            (1.0 - self.t.float() / self.episode_length).unsqueeze(-1),
        ]
        return torch.cat(parts, dim=-1)

    def done(self):
        return self.t >= self.episode_length

    def info(self, agent: Agent):
        return {"caught": self.caught[:, self.world.agents.index(agent)].float()}
