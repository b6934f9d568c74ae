"""MA-MuJoCo (gymnasium-robotics' MaMuJoCo) for TorchRL, as the paper uses it.

HalfCheetah split into agents ("2x3": two agents of three joints; "6x1": six agents
of one joint), ``agent_obsk=0``: each agent observes only its own joints (plus
MaMuJoCo's global categories), the paper's hardest setting. The full MuJoCo state
is the global ``"state"``. Episodes last 1000 steps (a truncation).

TorchRL's ``PettingZooWrapper`` fails on MaMuJoCo because ``step`` returns info
keys that ``reset`` did not (``'NoneType' object does not support item
assignment``); :class:`DropInfos` removes the per-agent infos, which the training
loop does not use.
"""

from __future__ import annotations

from pettingzoo.utils.wrappers import BaseParallelWrapper


class DropInfos(BaseParallelWrapper):
    """A PettingZoo parallel wrapper that returns empty per-agent infos at reset and step."""

    def reset(self, seed=None, options=None):
        observations, _ = self.env.reset(seed=seed, options=options)
        return observations, {agent: {} for agent in observations}

    def step(self, actions):
        observations, rewards, terminations, truncations, _ = self.env.step(actions)
        return observations, rewards, terminations, truncations, {agent: {} for agent in observations}

    def state(self):
        return self.env.state()


def halfcheetah(agent_conf: str, *, seed: int, device, agent_obsk: int = 0):
    """One MaMuJoCo HalfCheetah env with a single group ``"agents"`` and a global ``"state"``."""
    from gymnasium_robotics import mamujoco_v1
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import MarlGroupMapType

    env = mamujoco_v1.parallel_env("HalfCheetah", agent_conf, agent_obsk=agent_obsk)
    return PettingZooWrapper(
        DropInfos(env), group_map=MarlGroupMapType.ALL_IN_ONE_GROUP, return_state=True, seed=seed, device=device
    )
