"""D+'s tie rule (``positive_ties``): exact routing of hand-made episodes, against R_low, the moving
mean and a capacity counted in transitions; the rule survives state_dict and dumps/loads."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_pmic import DualProgressiveReplayBuffer

N_AGENTS = 3


def episodes(returns, lengths=None, tags=None):
    """One env's consecutive episodes; episode i has ``lengths[i]`` steps (default 4), each paying
    ``returns[i] / lengths[i]`` (exact in float32 for the lengths used here), and its observation is
    ``tags[i]`` (default i) on every step, so that the tests can tell equal-return episodes apart."""
    lengths = lengths or [4] * len(returns)
    tags = tags if tags is not None else list(range(len(returns)))
    lengths_t = torch.tensor(lengths)
    reward = (torch.tensor(returns, dtype=torch.float32) / lengths_t).repeat_interleave(lengths_t)
    n = int(lengths_t.sum())
    done = torch.zeros(n, 1, dtype=torch.bool)
    done[lengths_t.cumsum(0) - 1] = True
    return TensorDict(
        {
            "observation": torch.tensor(tags, dtype=torch.float32).repeat_interleave(lengths_t).unsqueeze(-1),
            "next": {"done": done, "agents": {"reward": reward.view(n, 1, 1).expand(n, N_AGENTS, 1).clone()}},
        },
        [n],
    )


def make_rb(positive, ties, **kwargs):
    return DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(10_000),
        batch_size=4,
        positive_capacity=positive,
        negative_capacity=1000,
        positive_ties=ties,
        **kwargs,
    )


def held(buffer):
    """``{tag: (return, transitions)}`` of the episodes a side buffer holds."""
    n = len(buffer)
    if not n:
        return {}
    data = buffer.storage[:n]
    out: dict[float, tuple[float, int]] = {}
    for tag, ret in zip(data["observation"].squeeze(-1).tolist(), data["episode_return"].tolist()):
        out[tag] = (ret, out.get(tag, (ret, 0))[1] + 1)
    return out


def test_the_default_keeps_the_oldest_of_a_tie_and_sends_the_newcomer_to_d_minus():
    rb = make_rb(8, "keep_oldest")
    rb.extend(episodes([5.0, 5.0, 5.0, 5.0]))
    assert held(rb.positive) == {0: (5.0, 4)}  # the 2nd ties R_low = 5: D- (the paper's strict rule)
    assert set(held(rb.negative)) == {1, 2, 3}
    assert rb.positive_ties == "keep_oldest"


def test_replace_oldest_lets_a_tie_in_and_renews_a_full_d_plus():
    rb = make_rb(8, "replace_oldest")  # two 4-step episodes
    rb.extend(episodes([5.0, 5.0]))
    assert held(rb.positive) == {0: (5.0, 4), 1: (5.0, 4)}  # a tie with room: in, nothing evicted
    rb.extend(episodes([5.0], tags=[2]))
    assert held(rb.positive) == {1: (5.0, 4), 2: (5.0, 4)}  # full: the oldest of that return goes
    rb.extend(episodes([5.0, 5.0, 5.0], tags=[3, 4, 5]))  # several ties in one batch: each replaces the oldest
    assert held(rb.positive) == {4: (5.0, 4), 5: (5.0, 4)}
    assert not held(rb.negative)
    rb.extend(episodes([4.0], tags=[6]))  # below R_low: D-, D+'s lowest never falls
    assert held(rb.positive) == {4: (5.0, 4), 5: (5.0, 4)} and held(rb.negative) == {6: (4.0, 4)}


def test_replace_oldest_evicts_every_lower_episode_before_any_tie():
    rb = make_rb(12, "replace_oldest")
    rb.extend(episodes([7.0, 6.0, 7.0], tags=[0, 1, 2]))
    rb.extend(episodes([7.0], tags=[3]))  # needs 4 slots: the 6 goes, the 7s stay
    assert held(rb.positive) == {0: (7.0, 4), 2: (7.0, 4), 3: (7.0, 4)}


def test_replace_oldest_counts_the_capacity_in_transitions():
    rb = make_rb(8, "replace_oldest")
    rb.extend(episodes([3.0, 3.0, 3.0], lengths=[2, 2, 4], tags=[0, 1, 2]))  # full: 2 + 2 + 4
    rb.extend(episodes([3.0], lengths=[4], tags=[3]))  # 4 slots: the two oldest 2-step episodes go
    assert held(rb.positive) == {2: (3.0, 4), 3: (3.0, 4)}
    rb.extend(episodes([1.0, 3.0], lengths=[2, 8], tags=[4, 5]))
    # an 8-step tie: both 4-step episodes go; the return-1 episode went to D- (below R_low)
    assert held(rb.positive) == {5: (3.0, 8)} and set(held(rb.negative)) == {4}


def test_a_tie_that_only_lower_and_tied_episodes_cannot_make_room_for_is_rejected_intact():
    for ties in ("keep_oldest", "replace_oldest"):
        rb = make_rb(8, ties)
        rb.extend(episodes([3.0, 4.0], tags=[0, 1]))
        rb.extend(episodes([3.0], lengths=[8], tags=[2]))  # needs all 8 slots; the 4 is higher: D-
        assert held(rb.positive) == {0: (3.0, 4), 1: (4.0, 4)}, ties
        assert set(held(rb.negative)) == {2}, ties
        # with a lower episode to go as well, the default still refuses to evict the tie
        rb2 = make_rb(8, ties)
        rb2.extend(episodes([2.0, 3.0], tags=[0, 1]))
        rb2.extend(episodes([3.0], lengths=[8], tags=[2]))
        expected = {2: (3.0, 8)} if ties == "replace_oldest" else {0: (2.0, 4), 1: (3.0, 4)}
        assert held(rb2.positive) == expected, ties


@pytest.mark.parametrize("ties", ["keep_oldest", "replace_oldest"])
def test_the_tie_rule_against_the_moving_mean(ties):
    rb = make_rb(100, ties, min_window_episodes=2)
    # 2 (threshold -inf), 4 (> R_low 2), 3 (= max(R_low 2, mean 3)), 2.5 (< mean 3), 2.875 (= mean, > R_low)
    rb.extend(episodes([2.0, 4.0, 3.0, 2.5, 2.875]))
    replace = ties == "replace_oldest"
    assert set(held(rb.positive)) == ({0, 1, 2, 4} if replace else {0, 1})
    assert set(held(rb.negative)) == ({3} if replace else {2, 3, 4})
    assert rb.moving_mean_return == pytest.approx((2 + 4 + 3 + 2.5 + 2.875) / 5)


def test_a_settled_policy_keeps_renewing_d_plus_when_the_mean_reaches_r_low():
    rb = make_rb(8, "replace_oldest", min_window_episodes=2)
    rb.extend(episodes([7.0] * 6))  # every return 7: R_low = moving mean = 7
    assert rb.threshold == 7.0
    assert held(rb.positive) == {4: (7.0, 4), 5: (7.0, 4)}  # the latest two


def test_state_dict_and_dumps_keep_the_rule_and_the_age_order(tmp_path):
    rb = make_rb(8, "replace_oldest")
    rb.extend(episodes([5.0, 5.0, 5.0]))  # D+ holds 1 and 2; 1 is the older
    from_state = make_rb(8, "replace_oldest")
    from_state.load_state_dict(rb.state_dict())
    rb.dumps(tmp_path / "rb")
    from_disk = make_rb(8, "replace_oldest")
    from_disk.loads(tmp_path / "rb")
    for buffer in (rb, from_state, from_disk):
        buffer.extend(episodes([5.0], tags=[3]))
        assert held(buffer.positive) == {2: (5.0, 4), 3: (5.0, 4)}
        assert "ties='replace_oldest'" in repr(buffer.positive.writer)


def test_an_unknown_tie_rule_is_refused_by_name():
    with pytest.raises(ValueError, match="positive_ties must be 'keep_oldest' or 'replace_oldest', got 'newest'"):
        make_rb(8, "newest")
