"""Predator-Prey as in the PMIC paper, as a VMAS scenario.

N predators (the learners, group ``"agents"``) chase one faster prey on an
unbounded plane with L landmarks (obstacles). Rules:

- **The prey is scripted**, not learned and not controlled by any action: at every
  step it flees, pushing away from each predator with a strength that falls with the
  squared distance, and back towards the centre once it is beyond ``bound``.
- **Team reward:** ``+contact_reward`` (10) for every predator touching the prey at
  that step, the same for every predator.
- **Partial observation:** a predator sees its own velocity and position, and the
  relative positions of the landmarks, of the other predators and of the prey (plus
  the prey's velocity) only within ``view_radius`` (0.25); entities further away
  read as zeros, with a 0/1 visibility flag each.
- Sizes and speeds are MPE's simple_tag: predators radius 0.075, max speed 1.0;
  prey radius 0.05, max speed 1.3 (faster); landmarks radius 0.2. Positions start
  uniform in [-1, 1]^2 (landmarks in [-0.9, 0.9]^2). Episodes last ``max_steps`` (25).

Scenario kwargs (each a named choice the paper leaves open): ``n_agents`` (predators,
default 3), ``n_landmarks`` (2), ``view_radius`` (0.25), ``contact_reward`` (10.0),
``bound`` (1.0).
"""

from __future__ import annotations

import torch
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import Color, ScenarioUtils


def _flee(prey: Agent, world: World, bound: float) -> None:
    """The prey's escape policy: repelled by every predator (1/d^2), pulled back inside ``bound``."""
    push = torch.zeros_like(prey.state.pos)
    for predator in world.agents:
        if predator is prey:
            continue
        away = prey.state.pos - predator.state.pos
        push += away / away.pow(2).sum(-1, keepdim=True).clamp_min(1e-4)
    beyond = (prey.state.pos.abs() - bound).clamp_min(0) * prey.state.pos.sign()
    push -= 10.0 * beyond
    direction = push / push.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    prey.action.u = direction * prey.u_range


class PredatorPrey(BaseScenario):
    """VMAS scenario: learning predators, one scripted prey, team reward per contact."""

    def make_world(self, batch_dim: int, device: torch.device, **kwargs):
        n_predators = kwargs.pop("n_agents", 3)
        n_landmarks = kwargs.pop("n_landmarks", 2)
        self.view_radius = kwargs.pop("view_radius", 0.25)
        self.contact_reward = kwargs.pop("contact_reward", 10.0)
        self.bound = kwargs.pop("bound", 1.0)
        ScenarioUtils.check_kwargs_consumed(kwargs, warn=False)
        world = World(batch_dim=batch_dim, device=device, x_semidim=None, y_semidim=None)
        for i in range(n_predators):
            world.add_agent(
                Agent(
                    name=f"agent_{i}",
                    collide=True,
                    shape=Sphere(radius=0.075),
                    u_multiplier=3.0,
                    max_speed=1.0,
                    color=Color.RED,
                )
            )
        bound = self.bound
        self.prey = Agent(
            name="prey",
            collide=True,
            shape=Sphere(radius=0.05),
            u_multiplier=4.0,
            max_speed=1.3,
            color=Color.GREEN,
            action_script=lambda agent, w: _flee(agent, w, bound),
        )
        world.add_agent(self.prey)
        for i in range(n_landmarks):
            world.add_landmark(
                Landmark(name=f"landmark_{i}", collide=True, shape=Sphere(radius=0.2), color=Color.BLACK)
            )
        return world

    @property
    def predators(self) -> list[Agent]:
        return [agent for agent in self.world.agents if agent is not self.prey]

    def reset_world_at(self, env_index: int | None = None):
        shape = (1, self.world.dim_p) if env_index is not None else (self.world.batch_dim, self.world.dim_p)
        for agent in self.world.agents:
            agent.set_pos(torch.empty(shape, device=self.world.device).uniform_(-1.0, 1.0), batch_index=env_index)
        for landmark in self.world.landmarks:
            landmark.set_pos(torch.empty(shape, device=self.world.device).uniform_(-0.9, 0.9), batch_index=env_index)

    def contacts(self) -> torch.Tensor:
        """How many predators touch the prey, per env: ``[batch]``."""
        return sum(self.world.is_overlapping(p, self.prey).float() for p in self.predators)

    def reward(self, agent: Agent):
        if agent is self.predators[0]:  # one team reward per step, computed once
            self.team_reward = self.contact_reward * self.contacts()
        return self.team_reward

    def _seen(self, agent: Agent, other) -> tuple[torch.Tensor, torch.Tensor]:
        offset = other.state.pos - agent.state.pos
        visible = (offset.norm(dim=-1, keepdim=True) <= self.view_radius).float()
        return offset * visible, visible

    def observation(self, agent: Agent):
        parts = [agent.state.vel, agent.state.pos]
        for landmark in self.world.landmarks:
            parts.extend(self._seen(agent, landmark))
        for other in self.predators:
            if other is not agent:
                parts.extend(self._seen(agent, other))
        offset, visible = self._seen(agent, self.prey)
        parts.extend([offset, self.prey.state.vel * visible, visible])
        return torch.cat(parts, dim=-1)
