"""Cooperative Navigation with the paper's reward, as a VMAS scenario.

VMAS's ``simple_spread`` counts the landmark term once per agent and each
collision once per ordered pair of agents. The paper's team reward (appendix A,
and the authors' code) is, at every step:

    r = - sum over landmarks of the nearest agent's distance
        - 1 for every colliding pair of agents
        + 1 when every landmark is occupied

Choices the paper leaves open, kept as scenario parameters:

- ``occupied_distance`` (default 0.15, an agent's radius): a landmark is occupied
  when some agent's centre is closer than this;
- the world, the agents (radius 0.15) and the landmarks are VMAS simple_spread's,
  placed uniformly in [-1, 1]^2 at reset; episodes last ``max_steps`` (25) steps.
"""

from __future__ import annotations

import torch
from vmas.scenarios.mpe.simple_spread import Scenario as SimpleSpread


class CooperativeNavigation(SimpleSpread):
    """VMAS simple_spread with the paper's team reward (the same for every agent).

    Scenario kwargs: ``n_agents`` (default 3; as many landmarks), ``occupied_distance``
    (default 0.15).
    """

    def make_world(self, batch_dim: int, device: torch.device, **kwargs):
        self.occupied_distance = kwargs.pop("occupied_distance", 0.15)
        return super().make_world(batch_dim, device, **kwargs)

    def reward(self, agent):
        if agent is self.world.agents[0]:  # one team reward per step, computed once
            agents = self.world.agents
            positions = torch.stack([a.state.pos for a in agents], dim=1)  # [B, n, 2]
            landmarks = torch.stack([lm.state.pos for lm in self.world.landmarks], dim=1)  # [B, m, 2]
            nearest = torch.cdist(landmarks, positions).amin(dim=-1)  # [B, m]
            collisions = torch.zeros(self.world.batch_dim, device=self.world.device)
            for i in range(len(agents)):
                for j in range(i + 1, len(agents)):
                    collisions += self.world.is_overlapping(agents[i], agents[j]).float()
            all_occupied = (nearest < self.occupied_distance).all(dim=-1).float()
            self.team_reward = -nearest.sum(-1) - collisions + all_occupied
        return self.team_reward
