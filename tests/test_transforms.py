"""PMICRewardTransform: exact arithmetic, no grad, stored data untouched, warm-up, keys, key errors."""

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.transforms import Compose

from torchrl_pmic import CLUB, MINE, DualProgressiveReplayBuffer, PMICRewardTransform

B, N_AGENTS, OBS, ACT = 32, 3, 4, 2


class StateSum(nn.Module):
    """A fixed 'estimator': per-sample sum of the joint state times a learnable scale."""

    def __init__(self, scale):
        super().__init__()
        self.scale = nn.Parameter(torch.tensor(float(scale)))

    def forward(self, state, action):
        return self.scale * state.sum(-1)


class ActionSum(StateSum):
    def forward(self, state, action):
        return self.scale * action.sum(-1)


def transitions(n=B, reward_key=("next", "agents", "reward")):
    td = TensorDict(
        {
            "agents": {
                "observation": torch.randn(n, N_AGENTS, OBS),
                "action": torch.randn(n, N_AGENTS, ACT),
            },
        },
        [n],
    )
    shape = (n, N_AGENTS, 1) if reward_key[-2:] == ("agents", "reward") else (n, 1)
    td[reward_key] = torch.randn(shape)
    return td


def make_transform(alpha=0.5, beta=2.0, **kwargs):
    kwargs.setdefault("state_key", ("agents", "observation"))
    kwargs.setdefault("action_key", ("agents", "action"))
    return PMICRewardTransform(StateSum(1.0), ActionSum(1.0), alpha=alpha, beta=beta, **kwargs)


def test_exact_arithmetic_and_bonus_key():
    td = transitions()
    expected_bonus = 0.5 * td["agents", "observation"].sum((-2, -1)) - 2.0 * td["agents", "action"].sum((-2, -1))
    reward = td["next", "agents", "reward"].clone()
    out = make_transform()(td.clone())
    torch.testing.assert_close(out["next", "pmic_reward"], expected_bonus.unsqueeze(-1))
    torch.testing.assert_close(out["next", "agents", "reward"], reward + expected_bonus.view(B, 1, 1))


def test_the_bonus_terms_are_written_apart_and_sum_to_the_bonus():
    td = transitions()
    out = make_transform()(td.clone())  # alpha 0.5 on the state's sum, beta 2 on the action's
    mine_term, club_term = out["next", "pmic_reward_mine"], out["next", "pmic_reward_club"]
    assert mine_term.shape == club_term.shape == (B, 1)
    assert torch.equal(mine_term.squeeze(-1), 0.5 * td["agents", "observation"].sum((-2, -1)))
    assert torch.equal(club_term.squeeze(-1), -2.0 * td["agents", "action"].sum((-2, -1)))
    assert torch.equal(mine_term + club_term, out["next", "pmic_reward"])  # the bonus is their sum, bit for bit
    t = make_transform(beta=0.0)  # a zero weight: that term is zeros
    out = t(td.clone())
    assert (out["next", "pmic_reward_club"] == 0).all()
    assert torch.equal(out["next", "pmic_reward_mine"], out["next", "pmic_reward"])
    mine_term, club_term = make_transform().bonus_terms(td)
    assert torch.equal(mine_term + club_term, make_transform().bonus(td))


def test_team_reward_key():
    td = transitions(reward_key=("next", "reward"))
    t = make_transform(reward_key=("next", "reward"))
    out = t(td.clone())
    torch.testing.assert_close(out["next", "reward"], td["next", "reward"] + out["next", "pmic_reward"])


def test_no_grad_reaches_the_estimators():
    t = make_transform()
    out = t(transitions())
    assert not out["next", "agents", "reward"].requires_grad
    assert not out["next", "pmic_reward"].requires_grad


def test_alpha_beta_change_during_training_and_zero_weights():
    t = make_transform()
    td = transitions()
    t.alpha, t.beta = 0.0, 1.0
    out = t(td.clone())
    torch.testing.assert_close(out["next", "pmic_reward"].squeeze(-1), -td["agents", "action"].sum((-2, -1)))
    t.beta = 0.0
    assert (t(td.clone())["next", "pmic_reward"] == 0).all()
    with pytest.raises(ValueError, match="alpha must be >= 0"):
        t.alpha = -0.1
    with pytest.raises(ValueError, match="mine is None"):
        PMICRewardTransform(None, ActionSum(1.0), alpha=0.1)
    PMICRewardTransform(None, ActionSum(1.0), alpha=0.0, beta=0.1)  # maximise-free ablation


def test_stored_data_unchanged_on_a_replay_buffer():
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=B)
    rb.append_transform(make_transform())
    data = transitions(100)
    rb.extend(data.clone())
    before = rb.storage[:100].clone()
    sample = rb.sample()
    assert (sample["next", "pmic_reward"] != 0).any()  # bonus applied from the first sample
    assert (rb.storage[:100] == before).all()
    assert ("next", "pmic_reward") not in rb.storage[:100].keys(True)


def test_works_inside_compose_on_a_buffer():
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=B, transform=Compose(make_transform()))
    rb.extend(transitions(100))
    sample = rb.sample()
    assert sample["next", "pmic_reward"].shape == (B, 1)
    assert (sample["next", "pmic_reward"] != 0).all()


def _episodes(n_episodes, length=5, offset=0.0):
    n = n_episodes * length
    td = transitions(n)
    done = torch.zeros(n, 1, dtype=torch.bool)
    done[length - 1 :: length] = True
    td["next", "done"] = done
    reward = offset + torch.arange(n, dtype=torch.float32)  # increasing returns: all enter D+
    td["next", "agents", "reward"] = reward.view(n, 1, 1).expand(n, N_AGENTS, 1).clone()
    return td


def test_warmup_on_a_dual_buffer():
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(1000), batch_size=B, positive_capacity=100)
    t = make_transform(warmup=20)
    rb.append_transform(t)
    assert t.warmup_source is rb.positive
    rb.extend(_episodes(3))  # 15 transitions in D+: still warming up
    assert not t.active
    assert (rb.sample()["next", "pmic_reward"] == 0).all()
    rb.extend(_episodes(1, offset=1000.0))
    assert len(rb.positive) >= 20 and t.active
    assert (rb.sample()["next", "pmic_reward"] != 0).any()


def test_warmup_attaches_through_constructor_and_compose():
    t = make_transform(warmup=7)
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(10), batch_size=2, transform=Compose(t))
    assert t.warmup_source is rb.positive


@pytest.mark.parametrize("how", ["append_compose", "insert", "nested_compose", "chain_append"])
def test_warmup_source_found_however_the_transform_joins_a_dual_buffer(how):
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(10), batch_size=2)
    t = make_transform(warmup=7)
    if how == "append_compose":
        rb.append_transform(Compose(t))
    elif how == "insert":
        rb.insert_transform(0, t)
    elif how == "nested_compose":
        rb.append_transform(Compose(Compose(t)))
    else:  # TorchRL's own Compose.append, past the buffer's methods
        rb.transform.append(t)
    assert t.warmup_source is rb.positive and not t.active
    assert not hasattr(rb, "_attach_transforms")  # no hook: the transform looks it up


def test_warmup_source_argument_wins_and_works_on_any_buffer():
    source = []  # anything with a len()
    t = make_transform(warmup=3, warmup_source=source)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=B)
    rb.append_transform(t)
    rb.extend(transitions(100))
    assert (rb.sample()["next", "pmic_reward"] == 0).all()
    source.extend(range(3))
    assert t.active and (rb.sample()["next", "pmic_reward"] != 0).any()
    dual = DualProgressiveReplayBuffer(storage=LazyTensorStorage(10), batch_size=2)
    own = make_transform(warmup_source=source)
    dual.append_transform(own)
    assert own.warmup_source is source  # its own source, not D+
    with pytest.raises(TypeError, match="len"):
        make_transform(warmup_source=object())


def test_no_warmup_outside_a_dual_buffer():
    t = make_transform()
    assert t.warmup_source is None and t.active
    TensorDictReplayBuffer(storage=LazyTensorStorage(10), transform=Compose(t))
    assert t.warmup_source is None and t.active


# ---------------------------------------------------------------- keys


def test_keys_are_one_record():
    t = make_transform(reward_key=("next", "agents", "reward"), bonus_key=("next", "bonus"))
    assert t.in_keys == [("agents", "observation"), ("agents", "action"), ("agents", "reward")]
    assert t.out_keys == [("agents", "reward"), "bonus", "pmic_reward_mine", "pmic_reward_club"]
    assert (t.reward_key, t.bonus_key) == (("next", "agents", "reward"), ("next", "bonus"))
    t.set_keys(reward=("next", "reward"), state="state", mine_bonus=("next", "mine"))
    assert t.reward_key == ("next", "reward") and t.tensor_keys.reward == ("next", "reward")
    assert t.in_keys == ["state", ("agents", "action"), "reward"]
    assert t.out_keys == ["reward", "bonus", "mine", "pmic_reward_club"]
    t.bonus_key, t.club_bonus_key = ("next", "pmic_reward"), ("next", "club")
    assert t.out_keys[1] == "pmic_reward" and t.tensor_keys.bonus == ("next", "pmic_reward")
    assert (t.mine_bonus_key, t.tensor_keys.club_bonus) == (("next", "mine"), ("next", "club"))
    t.set_keys(mine_bonus=None, club_bonus=None)
    assert t.out_keys[2:] == ["pmic_reward_mine", "pmic_reward_club"]
    t.set_keys(state=None, reward=None)  # None: back to the defaults
    assert t.state_key == "state" and t.reward_key == ("next", "agents", "reward")
    with pytest.raises(AttributeError, match="set_keys"):
        t.in_keys = ["state"]
    with pytest.raises(ValueError, match="observation"):
        t.set_keys(observation="obs")
    t.set_keys(state=("agents", "observation"))
    td = transitions()
    out = t.clone()(td.clone())  # the keys it names are the keys it reads
    assert ("next", "pmic_reward") in out.keys(True)


def test_missing_or_wrong_keys_give_clear_errors():
    t = make_transform()
    td = transitions()
    with pytest.raises(KeyError, match="observation"):
        t(td.exclude(("agents", "observation")))
    with pytest.raises(KeyError, match="reward"):
        t(td.exclude(("next", "agents", "reward")))
    bad = td.clone()
    bad["next", "agents", "reward"] = torch.zeros(B, N_AGENTS, 1, dtype=torch.long)
    with pytest.raises(TypeError, match="floating point"):
        t(bad)
    real = PMICRewardTransform(
        MINE(N_AGENTS * OBS + 1, N_AGENTS * ACT),
        CLUB(N_AGENTS * OBS, N_AGENTS * ACT),
        state_key=("agents", "observation"),
        action_key=("agents", "action"),
    )
    with pytest.raises(ValueError, match="state"):
        real(td.clone())


def test_real_estimators_on_a_buffer_batch():
    t = PMICRewardTransform(
        MINE(N_AGENTS * OBS, N_AGENTS * ACT),
        CLUB(N_AGENTS * OBS, N_AGENTS * ACT),
        state_key=("agents", "observation"),
        action_key=("agents", "action"),
    )
    td = transitions()
    out = t(td.clone())
    expected = 0.01 * t.mine(
        td["agents", "observation"].reshape(B, -1), td["agents", "action"].reshape(B, -1)
    ) - 0.1 * t.club(td["agents", "observation"].reshape(B, -1), td["agents", "action"].reshape(B, -1))
    torch.testing.assert_close(out["next", "pmic_reward"].squeeze(-1), expected.detach())


def test_scale_free_divides_each_term_by_its_running_rms_exactly():
    transform = make_transform(alpha=0.5, beta=2.0, scale_free=True, scale_momentum=0.9)
    first, second = transitions(), transitions()
    m2 = {"mine": 0.0, "club": 0.0}
    for step, td in enumerate((first, second), start=1):
        mine = td["agents", "observation"].sum((-2, -1)).double()
        club = td["agents", "action"].sum((-2, -1)).double()
        rms = {}
        for name, values in (("mine", mine), ("club", club)):  # the bias-corrected average, by hand
            m2[name] = 0.9 * m2[name] + 0.1 * float(values.pow(2).mean())
            rms[name] = (m2[name] / (1 - 0.9**step)) ** 0.5
        expected = 0.5 * mine / rms["mine"] - 2.0 * club / rms["club"]
        out = transform(td.clone())
        torch.testing.assert_close(out["next", "pmic_reward"].squeeze(-1), expected.float(), rtol=1e-5, atol=1e-6)
    # the first batch's terms have an RMS of exactly alpha and beta: the weights are in reward units
    fresh = make_transform(alpha=0.5, beta=2.0, scale_free=True)
    fresh.beta = 0.0
    assert float(fresh(first.clone())["next", "pmic_reward"].pow(2).mean().sqrt()) == pytest.approx(0.5, rel=1e-5)


def test_scale_free_state_is_in_the_state_dict_and_off_by_default():
    on = make_transform(scale_free=True)
    on(transitions())
    assert {"mine_scale.m2", "mine_scale.updates", "club_scale.m2", "club_scale.updates"} <= set(on.state_dict())
    restored = make_transform(scale_free=True)
    restored.load_state_dict(on.state_dict())
    td = transitions()
    torch.testing.assert_close(restored(td.clone())["next", "pmic_reward"], on(td.clone())["next", "pmic_reward"])
    off = make_transform()
    assert not any("scale" in key and "m2" in key for key in off.state_dict())
    assert "scale_free" not in repr(off) and "scale_free=True" in repr(on)
    with pytest.raises(ValueError, match=r"momentum must be in \[0, 1\), got 1.0"):
        make_transform(scale_free=True, scale_momentum=1.0)
