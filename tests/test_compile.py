"""``PMIC(compile=True)`` (``pmic.compile=true``): the estimators' step and the bonus through ``torch.compile``.

The compiled step computes what the eager one computes, to float32 rounding (inductor fuses and reorders
the arithmetic, so not bit for bit): the losses, the estimates, the parameters and Adam's state after each
step, and the bonus on a sample. The step is one graph (no graph break), and compiling in place leaves the
checkpoints' keys as they were.
"""

from __future__ import annotations

import copy

import torch
from test_levers import filled_pmic, parameters_and_adam

from torchrl_pmic.experiments.pmic import PMIC


def pmic_of(compile: bool) -> PMIC:
    """test_levers' PMIC on a D whose D+ and D- hold episodes, compiled or not: the same networks and data."""
    pmic = filled_pmic(seed=5)
    return PMIC(pmic.replay, pmic.transform, pmic.mi_loss, pmic.optimizer, compile=compile)


def test_the_compiled_step_and_bonus_compute_what_the_eager_ones_do_in_one_graph():
    torch._dynamo.reset()
    compiled, eager = pmic_of(compile=True), pmic_of(compile=False)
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
    restored = pmic_of(compile=False)
    restored.mi_loss.load_state_dict(copy.deepcopy(compiled.mi_loss.state_dict()))
    torch.testing.assert_close(dict(restored.mi_loss.named_parameters()), dict(compiled.mi_loss.named_parameters()))
