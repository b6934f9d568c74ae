"""torchrl_pmic.envs: the key contract every environment keeps."""
import pytest
import torch
from torchrl.envs import check_env_specs

from torchrl_pmic.envs import ENVS, make_env

pytest.importorskip("vmas")


@pytest.mark.parametrize("name, num_envs", [("vmas_simple_spread", 4), ("mpe2_simple_spread", 1), ("mpe2_simple_spread", 2)])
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
