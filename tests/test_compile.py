"""``PMIC(compile=True)`` (``pmic.compile=true``): the estimators' step and the bonus through ``torch.compile``.

The compiled step computes what the eager one computes, to float32 rounding (inductor fuses and reorders
the arithmetic, so not bit for bit): the losses, the estimates, the parameters and Adam's state after each
step, and the bonus on a sample. The step is one graph (no graph break), and compiling in place leaves the
checkpoints' keys as they were.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_pmic import CLUB, MINE, DualProgressiveReplayBuffer, PMICRewardTransform
from torchrl_pmic.experiments.pmic import PMIC
from torchrl_pmic.objectives import DualMILoss

STATE, ACTION = ("agents", "observation"), ("agents", "action")


def filled_pmic(compile: bool) -> PMIC:
    """A PMIC on a D whose D+ and D- hold episodes (8 envs, 5-step episodes of different returns),
    the same networks and data whatever ``compile``."""
    torch.manual_seed(0)
    mine, club = MINE(12, 6, hidden_dim=16, embed_dim=16), CLUB(12, 6, hidden_dim=8)
    replay = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(1000),
        batch_size=64,
        positive_capacity=60,
        negative_capacity=60,
        positive_batch_size=64,
        negative_batch_size=64,
        estimator_keys=[STATE, ACTION],
    )
    generator = torch.Generator().manual_seed(1)
    envs, steps = 8, 20
    data = TensorDict(
        {
            "agents": {
                "observation": torch.randn(envs, steps, 3, 4, generator=generator),
                "action": torch.rand(envs, steps, 3, 2, generator=generator) * 2 - 1,
            },
            "next": {
                "agents": {"reward": torch.randn(envs, steps, 3, 1, generator=generator)},
                "done": (torch.arange(steps) % 5 == 4).expand(envs, steps).unsqueeze(-1).clone(),
            },
        },
        [envs, steps],
    )
    replay.extend(data)
    transform = PMICRewardTransform(mine, club, alpha=0.01, beta=0.1, state_key=STATE, action_key=ACTION)
    transform.warmup = 2
    replay.append_transform(transform)
    loss_fn = DualMILoss(mine, club)
    loss_fn.set_keys(state=STATE, action=ACTION)
    return PMIC(replay, transform, loss_fn, torch.optim.Adam(loss_fn.parameters(), lr=1e-2), compile=compile)


def parameters_and_adam(pmic: PMIC) -> dict[str, torch.Tensor]:
    out = {name: parameter.detach().clone() for name, parameter in pmic.mi_loss.named_parameters()}
    for index, state in pmic.optimizer.state_dict()["state"].items():
        out.update({f"adam/{index}/{key}": value.clone() for key, value in state.items()})
    return out


def test_the_compiled_step_and_bonus_compute_what_the_eager_ones_do_in_one_graph():
    torch._dynamo.reset()
    compiled, eager = filled_pmic(compile=True), filled_pmic(compile=False)
    assert compiled.compiled and not eager.compiled
    graphs = torch._dynamo.utils.counters["stats"]
    for step in range(3):
        if step == 1:  # compiled by the first step; the later ones reuse its graph
            first = graphs["unique_graphs"]
            assert first >= 1
        torch.manual_seed(100 + step)  # the same D+ and D- batches on both sides
        got = compiled.estimator_step()
        torch.manual_seed(100 + step)
        want = eager.estimator_step()
        assert sorted(got) == ["club_log_var", "loss_club", "loss_mine", "mi_club", "mi_mine"]
        torch.testing.assert_close(got, want)
        torch.testing.assert_close(parameters_and_adam(compiled), parameters_and_adam(eager))
    # no recompilation from step to step, and the step in one graph
    assert graphs["unique_graphs"] == first
    assert not torch._dynamo.utils.counters["graph_break"], dict(torch._dynamo.utils.counters["graph_break"])

    torch.manual_seed(7)
    got = compiled.replay.sample()
    torch.manual_seed(7)
    want = eager.replay.sample()
    transform = compiled.transform
    for key in (("next", "agents", "reward"), transform.bonus_key, transform.mine_bonus_key, transform.club_bonus_key):
        torch.testing.assert_close(got.get(key), want.get(key), msg=str(key))
    assert not torch.equal(got.get(transform.bonus_key), torch.zeros_like(got.get(transform.bonus_key)))
    compiled.replay.sample()
    assert graphs["unique_graphs"] == first + 2  # MINE's and CLUB's forward for the bonus, compiled once

    # compiled in place: the checkpoints hold the same keys, and load into an eager PMIC
    assert compiled.mi_loss.state_dict().keys() == eager.mi_loss.state_dict().keys()
    restored = filled_pmic(compile=False)
    restored.mi_loss.load_state_dict(copy.deepcopy(compiled.mi_loss.state_dict()))
    torch.testing.assert_close(dict(restored.mi_loss.named_parameters()), dict(compiled.mi_loss.named_parameters()))
