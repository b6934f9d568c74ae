"""PMICRewardTransform: exact arithmetic, no grad, stored data untouched, warm-up, keys, key errors; TorchRL's
transform protocol (TransformBase: env checks with float32 and float64 rewards, Compose, model, replay buffer),
discrete actions, and the reward key a DualProgressiveReplayBuffer hands over."""

import ast
import copy
import inspect
import pickle
from functools import partial
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded, Composite, LazyTensorStorage, TensorDictReplayBuffer, Unbounded
from torchrl.envs import EnvBase, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.transforms import Compose
from torchrl.envs.utils import check_env_specs

import torchrl_pmic
from torchrl_pmic import (
    CLUB,
    MINE,
    CategoricalCLUB,
    CLUBLoss,
    DualProgressiveReplayBuffer,
    MINELoss,
    PMICRewardTransform,
)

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
    td["next", "done"] = (torch.arange(n) % 5 == 4).unsqueeze(-1)  # 5-step episodes, for a dual buffer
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


def test_mine_bonus_floor_floors_mines_value_in_the_bonus_only():
    td = transitions()
    mine = td["agents", "observation"].sum((-2, -1))
    club = td["agents", "action"].sum((-2, -1))
    assert (mine < 0).any() and (mine > 0).any()  # the floor has something to do
    out = make_transform(mine_bonus_floor=0.0)(td.clone())
    torch.testing.assert_close(out["next", "pmic_reward_mine"].squeeze(-1), 0.5 * mine.clamp_min(0.0))
    torch.testing.assert_close(out["next", "pmic_reward_club"].squeeze(-1), -2.0 * club)  # CLUB's term as it was
    below = make_transform(mine_bonus_floor=-1.5)(td.clone())["next", "pmic_reward_mine"].squeeze(-1)
    torch.testing.assert_close(below, 0.5 * mine.clamp_min(-1.5))
    assert "mine_bonus_floor=0.0" in repr(make_transform(mine_bonus_floor=0)) and "floor" not in repr(make_transform())
    with pytest.raises(ValueError, match="mine_bonus_floor must be a finite number of nats or None, got nan"):
        make_transform(mine_bonus_floor=float("nan"))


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


JOINS = ["constructor", "constructor_compose", "append", "append_compose", "nested_compose", "insert"]


def _join(how, t, **buffer_kwargs):
    """A DualProgressiveReplayBuffer that ``t`` joins the way ``how`` says."""
    transform = {"constructor": t, "constructor_compose": Compose(t)}.get(how)
    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(1000), batch_size=B, positive_capacity=100, transform=transform, **buffer_kwargs
    )
    if how == "append":
        rb.append_transform(t)
    elif how == "append_compose":
        rb.append_transform(Compose(t))
    elif how == "nested_compose":
        rb.append_transform(Compose(Compose(t)))
    elif how == "insert":
        rb.insert_transform(0, t)
    return rb


@pytest.mark.parametrize("how", JOINS)
def test_the_buffer_hands_its_positive_buffer_and_reward_key_to_a_transform_however_it_joins(how):
    t = make_transform(warmup=7)
    rb = _join(how, t, reward_key=("next", "reward"))
    assert t.warmup_source is rb.positive and not t.active
    assert t.reward_key == t.in_keys[2] == t.out_keys[0] == ("next", "reward")
    # held by the transform, not looked up: the link is its attribute
    assert vars(t)["_buffer_warmup_source"] is rb.positive


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_buffers_transform_waits_for_the_copys_own_positive_buffer(how):
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(1000), batch_size=B, positive_capacity=100)
    rb.append_transform(make_transform(warmup=20))
    rb.extend(_episodes(3))  # 15 transitions in D+: still warming up
    copied = pickle.loads(pickle.dumps(rb)) if how == "pickle" else copy.deepcopy(rb)
    t, t_copy = rb.transform[0], copied.transform[0]
    assert t_copy is not t and t_copy.warmup_source is copied.positive and not t_copy.active
    rb.extend(_episodes(1, offset=1000.0))  # the original's D+ reaches 20, not the copy's
    assert t.active and not t_copy.active
    assert (copied.sample()["next", "pmic_reward"] == 0).all()
    copied.extend(_episodes(1, offset=1000.0))
    assert t_copy.active and (copied.sample()["next", "pmic_reward"] != 0).any()
    copied.reward_key = ("next", "team")  # the copy's key reaches the copy's transform only
    assert t_copy.reward_key == ("next", "team") and t.reward_key == ("next", "agents", "reward")


@pytest.mark.parametrize("how", ["state_dict", "dumps"])
def test_a_restored_buffers_transform_counts_the_restored_positive_buffer(how, tmp_path):
    rb = _join("append", make_transform(warmup=20))
    rb.extend(_episodes(4))  # 20 transitions in D+: on
    fresh = _join("constructor_compose", make_transform(warmup=20))
    t = fresh.transform[0]
    assert not t.active
    if how == "state_dict":
        fresh.load_state_dict(rb.state_dict())
    else:
        rb.dumps(tmp_path / "rb")
        fresh.loads(tmp_path / "rb")
    assert t.warmup_source is fresh.positive and len(fresh.positive) == 20 and t.active
    assert (fresh.sample()["next", "pmic_reward"] != 0).any()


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


def test_keys_are_torchrl_in_keys_and_out_keys():
    t = make_transform(reward_key=("next", "agents", "reward"), bonus_key=("next", "bonus"))
    assert t.in_keys == [("agents", "observation"), ("agents", "action"), ("next", "agents", "reward")]
    assert t.out_keys == [("next", "agents", "reward"), ("next", "bonus"), ("next", "pmic_reward_mine")] + [
        ("next", "pmic_reward_club")
    ]
    assert not hasattr(t, "tensor_keys") and not hasattr(t, "set_keys")  # one key system
    # TorchRL's own in_keys and out_keys, set by Transform.__init__; the *_key attributes name their entries
    assert "in_keys" not in vars(PMICRewardTransform) and "out_keys" not in vars(PMICRewardTransform)
    assert [t.state_key, t.action_key, t.reward_key] == t.in_keys
    assert [t.reward_key, t.bonus_key, t.mine_bonus_key, t.club_bonus_key] == t.out_keys
    for name in ("state_key", "action_key", "reward_key", "bonus_key", "mine_bonus_key", "club_bonus_key"):
        with pytest.raises(AttributeError):
            setattr(t, name, ("next", "other"))
    # changed as on any TorchRL transform: both lists assigned, the reward in each
    t.in_keys = [("agents", "observation"), ("agents", "action"), ("next", "agents", "reward")]
    t.out_keys = [("next", "agents", "reward"), ("next", "pmic_reward"), ("next", "m"), ("next", "c")]
    assert (t.bonus_key, t.mine_bonus_key, t.club_bonus_key) == (("next", "pmic_reward"), ("next", "m"), ("next", "c"))
    out = t.clone()(transitions())  # the keys it names are the keys it reads and writes
    assert {("next", "pmic_reward"), ("next", "m"), ("next", "c")} <= set(out.keys(True))


def test_keys_through_transform_init():
    lists = PMICRewardTransform(
        StateSum(1.0),
        ActionSum(1.0),
        alpha=0.5,
        beta=2.0,
        in_keys=[("agents", "observation"), ("agents", "action"), ("next", "agents", "reward")],
        out_keys=[("next", "agents", "reward"), ("next", "b"), ("next", "m"), ("next", "c")],
    )
    named = make_transform(bonus_key=("next", "b"), mine_bonus_key=("next", "m"), club_bonus_key=("next", "c"))
    assert (lists.in_keys, lists.out_keys) == (named.in_keys, named.out_keys)
    td = transitions()
    assert (lists(td.clone()) == named(td.clone())).all()
    with pytest.raises(TypeError, match="in_keys=.*or state_key, not both"):
        PMICRewardTransform(None, None, 0, 0, in_keys=["s", "a", ("next", "r")], state_key="s")
    with pytest.raises(ValueError, match=r"in_keys must list 3 keys, \[state, action, reward\], got \['state'\]"):
        PMICRewardTransform(None, None, 0, 0, in_keys="state")
    with pytest.raises(ValueError, match=r"out_keys\[0\] must be in_keys\[2\]"):
        PMICRewardTransform(None, None, 0, 0, out_keys=[("next", "r"), ("next", "b"), ("next", "m"), ("next", "c")])
    with pytest.raises(ValueError, match="out_keys must list 4 keys"):
        PMICRewardTransform(None, None, 0, 0, out_keys=[("next", "agents", "reward")])


def test_default_keys_agree_with_the_losses_and_the_buffer():
    t = PMICRewardTransform(MINE(4, 2), CLUB(4, 2))
    for loss in (MINELoss(MINE(4, 2)), CLUBLoss(CLUB(4, 2))):
        assert (t.state_key, t.action_key) == (loss.tensor_keys.state, loss.tensor_keys.action)
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(10))
    assert t.reward_key == rb.reward_key == ("next", "agents", "reward")  # TorchRL's multi-agent reward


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


def test_reward_units_divide_each_term_by_its_running_rms_exactly():
    transform = make_transform(alpha=0.5, beta=2.0, weights="reward_units", scale_momentum=0.9)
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
    fresh = make_transform(alpha=0.5, beta=2.0, weights="reward_units")
    fresh.beta = 0.0
    assert float(fresh(first.clone())["next", "pmic_reward"].pow(2).mean().sqrt()) == pytest.approx(0.5, rel=1e-5)


def test_reward_units_state_is_in_the_state_dict_and_off_by_default():
    on = make_transform(weights="reward_units")
    on(transitions())
    assert {"mine_scale.m2", "mine_scale.updates", "club_scale.m2", "club_scale.updates"} <= set(on.state_dict())
    assert not any(key.startswith("reward_scale") for key in on.state_dict())
    restored = make_transform(weights="reward_units")
    restored.load_state_dict(on.state_dict())
    td = transitions()
    torch.testing.assert_close(restored(td.clone())["next", "pmic_reward"], on(td.clone())["next", "pmic_reward"])
    off = make_transform()
    assert not any(key.startswith(("mine_scale", "club_scale", "reward_scale")) for key in off.state_dict())
    assert "weights" not in repr(off) and "weights='reward_units'" in repr(on)
    with pytest.raises(ValueError, match=r"momentum must be in \[0, 1\), got 1.0"):
        make_transform(weights="reward_units", scale_momentum=1.0)


def test_reward_scale_weights_are_fractions_of_the_rewards_running_mean_magnitude_exactly():
    transform = make_transform(alpha=0.5, beta=2.0, weights="reward_scale", scale_momentum=0.9)
    m2 = {"mine": 0.0, "club": 0.0}
    m1 = 0.0
    for step in (1, 2):
        td = transitions()
        td["next", "agents", "reward"] = td["next", "agents", "reward"] * 10.0 * step
        values = {
            "mine": td["agents", "observation"].sum((-2, -1)).double(),
            "club": td["agents", "action"].sum((-2, -1)).double(),
            "reward": td["next", "agents", "reward"].double(),  # every agent's reward: the bonus is added to each
        }
        rms = {}
        for name in ("mine", "club"):  # the bias-corrected averages, by hand
            m2[name] = 0.9 * m2[name] + 0.1 * float(values[name].pow(2).mean())
            rms[name] = (m2[name] / (1 - 0.9**step)) ** 0.5
        m1 = 0.9 * m1 + 0.1 * float(values["reward"].abs().mean())
        reward_scale = m1 / (1 - 0.9**step)
        assert min(rms["mine"], rms["club"]) > 0.1  # above the floor: the plain ratio
        expected = reward_scale * (0.5 * values["mine"] / rms["mine"] - 2.0 * values["club"] / rms["club"])
        out = transform(td.clone())
        torch.testing.assert_close(out["next", "pmic_reward"].squeeze(-1), expected.float(), rtol=1e-5, atol=1e-5)
        assert float(transform.reward_scale.value) == pytest.approx(reward_scale, rel=1e-5)


def test_reward_scale_bonus_follows_the_rewards_units():
    td = transitions()
    small, large = make_transform(weights="reward_scale"), make_transform(weights="reward_scale")
    bonus_small = small(td.clone())["next", "pmic_reward"]
    scaled = td.clone()
    scaled["next", "agents", "reward"] = scaled["next", "agents", "reward"] * 1000.0
    bonus_large = large(scaled)["next", "pmic_reward"]
    # float32: the two scales are means of differently rounded rewards, equal to about 1e-6 relative, and the
    # bonus of a sample near 0 is a difference of two terms, so its rounding is relative to the terms
    torch.testing.assert_close(bonus_large, 1000.0 * bonus_small, rtol=1e-4, atol=1e-4)
    # alpha alone: the first batch's bonus has an RMS of alpha times the reward's mean magnitude
    alone = make_transform(alpha=0.25, beta=0.0, weights="reward_scale")
    reward_size = float(td["next", "agents", "reward"].abs().mean())
    bonus_rms = float(alone(td.clone())["next", "pmic_reward"].pow(2).mean().sqrt())
    assert bonus_rms == pytest.approx(0.25 * reward_size, rel=1e-5)
    # a sparse reward (one payment in 50 steps) scales the bonus by its typical size per step, not its RMS
    sparse = td.clone()
    paid = torch.zeros_like(sparse["next", "agents", "reward"]).flatten()
    paid[::50] = 10.0
    sparse["next", "agents", "reward"] = paid.reshape(sparse["next", "agents", "reward"].shape)
    sparse_alone = make_transform(alpha=0.25, beta=0.0, weights="reward_scale")
    sparse_rms = float(sparse_alone(sparse)["next", "pmic_reward"].pow(2).mean().sqrt())
    assert sparse_rms == pytest.approx(0.25 * float(paid.abs().mean()), rel=1e-5)
    # no reward yet (a sparse task): no bonus
    silent = td.clone()
    silent["next", "agents", "reward"] = torch.zeros_like(silent["next", "agents", "reward"])
    assert not make_transform(weights="reward_scale")(silent)["next", "pmic_reward"].any()


def test_reward_scale_floor_keeps_near_zero_estimates_small():
    def tiny_mine(**weights):  # MINE's estimates a few thousandths of a nat (an untrained estimator)
        return PMICRewardTransform(
            StateSum(1e-3),
            ActionSum(1.0),
            alpha=0.5,
            beta=0.0,
            state_key=("agents", "observation"),
            action_key=("agents", "action"),
            **weights,
        )

    td = transitions()
    reward_size = float(td["next", "agents", "reward"].abs().mean())
    for floor in (0.1, 0.5):  # divided by the floor, not their RMS
        transform = tiny_mine(weights="reward_scale", estimate_floor=floor)
        mine = 1e-3 * td["agents", "observation"].sum((-2, -1)).double()
        assert float(mine.pow(2).mean().sqrt()) < floor
        expected = 0.5 * reward_size * mine / floor
        out = transform(td.clone())["next", "pmic_reward"].squeeze(-1)
        torch.testing.assert_close(out, expected.float(), rtol=1e-5, atol=1e-7)
    # the same estimates with weights="reward_units" are divided by their own RMS: a term of full size
    units = tiny_mine(weights="reward_units")
    assert float(units(td.clone())["next", "pmic_reward"].pow(2).mean().sqrt()) == pytest.approx(0.5, rel=1e-4)


def test_reward_scale_state_is_in_the_state_dict_and_bad_options_are_named():
    on = make_transform(weights="reward_scale")
    on(transitions())
    assert {"reward_scale.m1", "reward_scale.updates", "mine_scale.m2", "club_scale.m2"} <= set(on.state_dict())
    restored = make_transform(weights="reward_scale")
    restored.load_state_dict(on.state_dict())
    td = transitions()
    torch.testing.assert_close(restored(td.clone())["next", "pmic_reward"], on(td.clone())["next", "pmic_reward"])
    assert "weights='reward_scale'" in repr(on)
    with pytest.raises(ValueError, match="weights must be 'nats', 'reward_units' or 'reward_scale', got 'bits'"):
        make_transform(weights="bits")
    with pytest.raises(ValueError, match="estimate_floor must be a positive number of nats, got 0.0"):
        make_transform(weights="reward_scale", estimate_floor=0.0)


def test_reward_scale_warms_up_with_the_bonus():
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(100), batch_size=8, positive_capacity=50)
    transform = make_transform(weights="reward_scale", warmup=10_000)  # more than D+ will hold
    rb.append_transform(transform)
    rb.extend(transitions())
    assert not rb.sample()["next", "pmic_reward"].any()
    assert int(transform.reward_scale.updates) == 0  # no bonus computed: nothing folded in


# ---------------------------------------------------------------- TorchRL's transform protocol (TransformBase)

STATE = 4


class PointEnv(EnvBase):
    """A small env with a global ``"state"``, a continuous ``"action"`` and a reward of a chosen dtype."""

    def __init__(self, reward_dtype=None, batch_size=()):
        super().__init__(batch_size=torch.Size(batch_size))
        shape = self.batch_size
        self.observation_spec = Composite(state=Unbounded((*shape, STATE)), shape=shape)
        self.action_spec = Bounded(-1.0, 1.0, (*shape, ACT))
        self.reward_spec = Unbounded((*shape, 1), dtype=reward_dtype or torch.get_default_dtype())
        self.rng = torch.Generator().manual_seed(0)

    def _reset(self, tensordict):
        shape = self.batch_size
        flags = torch.zeros(*shape, 1, dtype=torch.bool)
        state = torch.randn(*shape, STATE, generator=self.rng)
        return TensorDict({"state": state, "done": flags, "terminated": flags.clone()}, shape)

    def _step(self, tensordict):
        shape = self.batch_size
        state = tensordict["state"] + tensordict["action"].sum(-1, keepdim=True)
        reward = state.sum(-1, keepdim=True).to(self.reward_spec.dtype)
        flags = torch.zeros(*shape, 1, dtype=torch.bool)
        return TensorDict({"state": state, "reward": reward, "done": flags, "terminated": flags.clone()}, shape)

    def _set_seed(self, seed):
        self.rng = torch.Generator().manual_seed(seed or 0)


def point_transform(**kwargs):
    kwargs.setdefault("reward_key", ("next", "reward"))
    return PMICRewardTransform(StateSum(1.0), ActionSum(1.0), alpha=0.5, beta=2.0, warmup=0, **kwargs)


def transformed_point_env(reward_dtype):
    return TransformedEnv(PointEnv(reward_dtype), point_transform())


def _check_bonus_on_a_rollout(env):
    check_env_specs(env)
    rollout = env.rollout(4)
    bonus = rollout["next", "pmic_reward"]
    assert bonus.shape == (*env.batch_size, 4, 1) and (bonus != 0).any()
    assert bonus.dtype == rollout["next", "reward"].dtype
    assert torch.equal(rollout["next", "pmic_reward_mine"] + rollout["next", "pmic_reward_club"], bonus)


class TestPMICRewardTransformProtocol:
    """The checks TorchRL's ``TransformBase`` asks of every transform (its test/transforms suite)."""

    @pytest.mark.parametrize("reward_dtype", [torch.float32, torch.float64])
    def test_single_trans_env_check(self, reward_dtype):
        env = TransformedEnv(PointEnv(reward_dtype), point_transform())
        _check_bonus_on_a_rollout(env)
        assert env.observation_spec["pmic_reward"].dtype == reward_dtype  # the specs follow the reward

    def test_single_trans_env_check_under_float64_default_dtype(self):
        default = torch.get_default_dtype()
        torch.set_default_dtype(torch.float64)
        try:
            env = TransformedEnv(PointEnv(), point_transform())
            _check_bonus_on_a_rollout(env)
            assert env.reset()["pmic_reward"].dtype == torch.float64
        finally:
            torch.set_default_dtype(default)

    def test_serial_trans_env_check(self):
        env = SerialEnv(2, lambda: TransformedEnv(PointEnv(torch.float64), point_transform()))
        _check_bonus_on_a_rollout(env)

    def test_trans_serial_env_check(self):
        env = TransformedEnv(SerialEnv(2, lambda: PointEnv(torch.float64)), point_transform())
        _check_bonus_on_a_rollout(env)

    @pytest.mark.slow
    def test_parallel_trans_env_check(self):
        env = ParallelEnv(2, partial(transformed_point_env, torch.float64))
        try:
            _check_bonus_on_a_rollout(env)
        finally:
            env.close()

    @pytest.mark.slow
    def test_trans_parallel_env_check(self):
        env = TransformedEnv(ParallelEnv(2, partial(PointEnv, torch.float64)), point_transform())
        try:
            _check_bonus_on_a_rollout(env)
        finally:
            env.close()

    def test_transform_no_env(self):
        td = transitions()
        out = make_transform()(td.clone())
        expected = 0.5 * td["agents", "observation"].sum((-2, -1)) - 2.0 * td["agents", "action"].sum((-2, -1))
        torch.testing.assert_close(out["next", "pmic_reward"].squeeze(-1), expected)

    def test_transform_compose(self):
        td = transitions()
        alone, composed = make_transform(), Compose(make_transform())
        assert (composed(td.clone()) == alone(td.clone())).all()

    def test_transform_env(self):
        env = TransformedEnv(PointEnv(torch.float64, batch_size=(3,)), point_transform())
        reset = env.reset()
        for key in ("pmic_reward", "pmic_reward_mine", "pmic_reward_club"):  # no step yet, no bonus
            assert reset[key].shape == (3, 1) and reset[key].dtype == torch.float64 and (reset[key] == 0).all()
        step = env.rand_step(reset)
        state, action = reset["state"], step["action"]
        expected = 0.5 * state.sum(-1) - 2.0 * action.sum(-1)  # s and u of the step's input
        torch.testing.assert_close(step["next", "pmic_reward"].squeeze(-1), expected.double())
        base = PointEnv(torch.float64, batch_size=(3,))
        base_reward = base._step(step.select("state", "action"))["reward"]
        torch.testing.assert_close(step["next", "reward"], base_reward + step["next", "pmic_reward"])

    def test_transform_model(self):
        model = nn.Sequential(make_transform(), nn.Identity())
        td = transitions()
        out = model(td.clone())
        assert ("next", "pmic_reward") in out.keys(True)

    @pytest.mark.parametrize("rb_type", [TensorDictReplayBuffer, DualProgressiveReplayBuffer])
    def test_transform_rb(self, rb_type):
        rb = rb_type(storage=LazyTensorStorage(100), batch_size=B)
        rb.append_transform(make_transform(warmup=0))
        rb.extend(transitions(100))
        sample = rb.sample()
        assert sample["next", "pmic_reward"].shape == (B, 1) and (sample["next", "pmic_reward"] != 0).all()

    def test_transform_inverse(self):
        td = transitions()
        assert (make_transform().inv(td.clone()) == td).all()  # nothing on the way in: data is stored as given


# ---------------------------------------------------------------- discrete actions, as TorchRL stores them

N_ACTIONS = 5


def discrete_transitions(n=B):
    index = torch.randint(N_ACTIONS, (n, N_AGENTS))
    td = transitions(n)
    td["agents", "action"] = index
    td["agents", "action_one_hot"] = torch.nn.functional.one_hot(index, N_ACTIONS)  # int64, as VMAS gives
    return td


@pytest.mark.parametrize("action", ["index", "one_hot"])
def test_integer_actions_give_the_bonus_of_their_float_one_hot(action):
    torch.manual_seed(0)
    mine = MINE(N_AGENTS * OBS, N_AGENTS * N_ACTIONS)
    club = CategoricalCLUB(N_AGENTS * OBS, N_ACTIONS, n_agents=N_AGENTS)
    key = ("agents", "action") if action == "index" else ("agents", "action_one_hot")
    td = discrete_transitions()
    floats = td.clone()
    floats[key] = torch.nn.functional.one_hot(td["agents", "action"], N_ACTIONS).float()
    kwargs = dict(state_key=("agents", "observation"), action_key=key, alpha=0.3, beta=0.2, warmup=0)
    integer_out = PMICRewardTransform(mine, club, **kwargs)(td.clone())
    float_out = PMICRewardTransform(mine, club, **kwargs)(floats)
    for name in ("pmic_reward", "pmic_reward_mine", "pmic_reward_club"):
        torch.testing.assert_close(integer_out["next", name], float_out["next", name], rtol=0, atol=0)


def test_integer_action_indices_with_alpha_zero_need_only_the_categorical_club():
    club = CategoricalCLUB(N_AGENTS * OBS, N_ACTIONS, n_agents=N_AGENTS)
    t = PMICRewardTransform(None, club, alpha=0.0, state_key=("agents", "observation"), action_key=("agents", "action"))
    out = t(discrete_transitions())
    assert torch.isfinite(out["next", "pmic_reward"]).all() and (out["next", "pmic_reward"] != 0).any()


def test_integer_action_indices_without_sizes_are_refused_with_what_to_pass():
    t = PMICRewardTransform(
        MINE(N_AGENTS * OBS, N_AGENTS * N_ACTIONS),
        CLUB(N_AGENTS * OBS, N_AGENTS * N_ACTIONS),
        state_key=("agents", "observation"),
        action_key=("agents", "action"),
    )
    with pytest.raises(TypeError, match=r"\('agents', 'action'\) holds integers.*\(32, 3\).*action_sizes="):
        t(discrete_transitions())
    t.action_sizes = (N_ACTIONS,) * N_AGENTS
    assert torch.isfinite(t(discrete_transitions())["next", "pmic_reward"]).all()


# ---------------------------------------------------------------- one reward key for the buffer and its transform


@pytest.mark.parametrize("how", ["append", "constructor_compose", "insert"])
def test_the_buffers_reward_key_reaches_a_transform_given_none(how):
    team = ("next", "reward")
    t = make_transform(warmup=0)
    rb = _join(how, t, reward_key=team)
    data = transitions(100, reward_key=team)
    rb.extend(data)
    sample = rb.sample()
    assert t.reward_key == team and t.in_keys[2] == t.out_keys[0] == team
    assert ("next", "agents", "reward") not in sample.keys(True)
    torch.testing.assert_close(
        sample["next", "reward"], data["next", "reward"][sample["index"]] + sample["next", "pmic_reward"]
    )
    rb.reward_key = ("next", "team_reward")  # the buffer's key, changed, reaches it too
    assert t.reward_key == ("next", "team_reward")


def test_a_reward_key_given_to_the_transform_stays():
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(10), reward_key=("next", "reward"))
    named = make_transform(reward_key=("next", "agents", "reward"))
    listed = PMICRewardTransform(
        StateSum(1.0),
        ActionSum(1.0),
        in_keys=[("agents", "observation"), ("agents", "action"), ("next", "agents", "reward")],
    )
    free = make_transform()
    for t in (named, listed, free):
        rb.append_transform(t)
    assert named.reward_key == listed.reward_key == ("next", "agents", "reward") and free.reward_key == (
        "next",
        "reward",
    )
    rb.reward_key = ("next", "other")  # the buffer's key, changed, reaches the one given none only
    assert named.reward_key == listed.reward_key == ("next", "agents", "reward")
    assert free.reward_key == free.out_keys[0] == ("next", "other")
    assert all(t.warmup_source is rb.positive for t in (named, listed, free))


def _functions_touching(paths, names, *, strings=True):
    """``{name: {"file.py:function", ...}}``: the functions whose code names any of ``names``, as an
    attribute or (with ``strings``) as a string such as ``__dict__.get("_container")``."""
    where: dict[str, set[str]] = {name: set() for name in names}
    for path in paths:
        for function in ast.walk(ast.parse(path.read_text())):
            if not isinstance(function, ast.FunctionDef):
                continue
            for node in ast.walk(function):
                name = node.value if strings and isinstance(node, ast.Constant) else getattr(node, "attr", None)
                if name in where:
                    where[name].add(f"{path.name}:{function.name}")
    return where


def test_torchrl_internals_are_touched_in_one_function_each():
    """A storage's length (the plugin) and a lazy storage's allocation (the runner's checkpoints) have no
    public hook in TorchRL: each is read or written in one function that says so, and nowhere else. The
    transform's container is not read at all: the buffer hands its transforms what they share. (A writer's
    own ``self._storage``, which TorchRL's ``Writer`` base class sets for its subclasses, is not counted.)"""
    package = Path(inspect.getfile(torchrl_pmic)).parent
    plugin = _functions_touching(package.glob("*.py"), ("_container", "_len", "_init"))
    assert plugin == {"_container": set(), "_len": {"writers.py:_set_storage_length"}, "_init": set()}
    # attributes only: the runner's strings include the "_init" of an exploration module's "sigma_init"
    runner_files = (package / "experiments").glob("*.py")
    runner = _functions_touching(runner_files, ("_container", "_len", "_storage", "_init"), strings=False)
    assert runner == {
        "_container": set(),
        "_len": set(),
        "_storage": {"checkpoint.py:_allocate"},
        "_init": {"checkpoint.py:_allocate"},
    }


def test_no_method_of_torchrls_buffers_is_called_past_a_subclass():
    """``TensorDictReplayBuffer.extend(rb, ...)`` on a DualProgressiveReplayBuffer skips its routing unseen:
    the runner says ``rb.extend(..., route=False)`` instead."""
    package = Path(inspect.getfile(torchrl_pmic)).parent
    past = [
        f"{path.name}:{node.lineno}"
        for path in [*package.glob("*.py"), *(package / "experiments").glob("*.py")]
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and isinstance(node.func.value, ast.Name)
        and node.func.value.id.endswith("ReplayBuffer")
    ]
    assert past == []
