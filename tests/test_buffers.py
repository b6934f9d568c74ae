"""Du-PCB routing rules, stitching, segments and checkpoint round trips."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_pmic import DualProgressiveReplayBuffer

N_AGENTS = 3


def episodes_batch(returns, length=4, start_obs=0.0):
    """One env, consecutive episodes of ``length`` steps; each step pays ``return / length``.

    The default length 4 keeps the per-step rewards exact in float32, so ties are ties.
    """
    n = len(returns) * length
    reward = torch.tensor(returns, dtype=torch.float32).repeat_interleave(length) / length
    done = torch.zeros(n, 1, dtype=torch.bool)
    done[length - 1 :: length] = True
    return TensorDict(
        {
            "observation": start_obs + torch.arange(n, dtype=torch.float32).unsqueeze(-1),
            "next": {
                "done": done,
                "agents": {"reward": reward.view(n, 1, 1).expand(n, N_AGENTS, 1).clone()},
            },
        },
        [n],
    )


def make_rb(positive=10, negative=10, batch_size=4, **kwargs):
    return DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(10_000),
        batch_size=batch_size,
        positive_capacity=positive,
        negative_capacity=negative,
        **kwargs,
    )


def stored_returns(buffer):
    """Episode returns in storage order (one entry per transition)."""
    n = len(buffer)
    return buffer.storage[:n]["episode_return"].tolist() if n else []


def test_routing_threshold_and_ties():
    rb = make_rb(positive=100, negative=100)
    # 1st beats -inf, 2nd ties R_low=1 -> negative, 3rd beats R_low -> positive
    rb.extend(episodes_batch([1.0, 1.0, 2.0]))
    assert sorted(rb.positive.writer.returns()) == [1.0, 2.0]
    assert stored_returns(rb.negative) == [1.0] * 4
    assert rb.threshold == 1.0  # fewer than 10 episodes: R_low alone


def test_moving_mean_joins_after_min_window_episodes():
    rb = make_rb(positive=100, negative=100, window=4, min_window_episodes=4)
    rb.extend(episodes_batch([5.0, 1.0, 1.0]))
    assert rb.threshold == 5.0 and math.isclose(rb.moving_mean_return, 7 / 3)
    rb.extend(episodes_batch([9.0]))  # 9 > 5 -> positive; now 4 episodes in the window
    assert rb.threshold == max(5.0, (5 + 1 + 1 + 9) / 4)
    rb.extend(episodes_batch([20.0, 30.0]))  # window keeps the last 4: 1, 9, 20, 30
    assert math.isclose(rb.moving_mean_return, (1 + 9 + 20 + 30) / 4)
    assert rb.threshold == 15.0
    rb.extend(episodes_batch([14.0]))  # above R_low=5 but not above the mean of the last 4
    assert 14.0 not in rb.positive.writer.returns()
    assert stored_returns(rb.negative)[-1] == 14.0


def test_window_smaller_than_min_window_episodes_applies_from_the_tenth_episode():
    # M = 5 < 10: the mean of the last five joins the threshold once ten episodes finished.
    rb = make_rb(positive=100, negative=100, window=5)
    rb.extend(episodes_batch([0.0] * 8 + [-4.0]))  # 9 episodes: R_low alone (0 entered D+ first)
    assert rb.threshold == 0.0
    rb.extend(episodes_batch([8.0]))  # the 10th episode: 8 > 0 -> D+
    assert math.isclose(rb.moving_mean_return, (0 + 0 + 0 - 4 + 8) / 5)
    assert rb.threshold == 0.8  # max(R_low=0, mean of the last five)
    rb.extend(episodes_batch([0.5]))  # above R_low=0 but not above the moving mean 0.8
    assert stored_returns(rb.negative)[-1] == 0.5
    rb.extend(episodes_batch([1.0]))  # beats the mean of 0, 0, -4, 8, 0.5 = 0.9
    assert 1.0 in rb.positive.writer.returns()


def test_positive_evicts_lowest_and_minimum_never_falls():
    rb = make_rb(positive=8, negative=100)  # two 4-step episodes fit
    minima = []
    for ret in [1.0, 3.0, 2.0, 5.0, 4.0, 6.0]:
        rb.extend(episodes_batch([ret]))
        if len(rb.positive) == 8:
            minima.append(rb.positive.writer.min_return())
    assert sorted(rb.positive.writer.returns()) == [5.0, 6.0]
    assert minima == sorted(minima)
    assert len(rb.positive) == 8
    # every stored transition belongs to a kept episode
    assert sorted(set(stored_returns(rb.positive))) == [5.0, 6.0]
    # each beat R_low on arrival; evicted episodes leave D+ and go nowhere else
    assert len(rb.negative) == 0
    assert len(rb) == 24


def test_negative_is_fifo():
    rb = make_rb(positive=100, negative=8)
    rb.extend(episodes_batch([9.0]))  # positive
    rb.extend(episodes_batch([1.0, 2.0, 3.0]))  # all negative, only the last 8 transitions fit
    assert len(rb.negative) == 8
    assert sorted(set(stored_returns(rb.negative))) == [2.0, 3.0]
    rb.extend(episodes_batch([4.0]))  # overwrites the oldest (return 2)
    assert sorted(set(stored_returns(rb.negative))) == [3.0, 4.0]


def test_episode_split_across_two_extend_calls():
    rb = make_rb(positive=100, negative=100)
    full = episodes_batch([2.0, 7.0], length=6)
    rb.extend(full[:4])
    assert len(rb) == 4 and len(rb.positive) == len(rb.negative) == 0
    rb.extend(full[4:9])  # first episode ends at step 5; second is half done
    assert rb.positive.writer.returns() == [2.0]
    rb.extend(full[9:])
    assert sorted(rb.positive.writer.returns()) == [2.0, 7.0]
    # the stitched episode is stored whole and in order
    obs = rb.positive.storage[: len(rb.positive)]["observation"].squeeze(-1)
    assert sorted(obs.tolist()) == list(range(12))


def test_several_envs_finish_at_different_steps():
    rb = make_rb(positive=100, negative=100)
    T = 6
    done = torch.zeros(2, T, 1, dtype=torch.bool)
    done[0, 1] = done[0, 5] = True  # env 0: episodes of 2 and 4 steps
    done[1, 3] = True  # env 1: one of 4 steps, then 2 pending
    reward = torch.zeros(2, T, N_AGENTS, 1)
    reward[0, 0:2] = 1.0  # return 2 (ends at t=1)
    reward[0, 2:6] = 0.5  # return 2 (ends at t=5)
    reward[1, 0:4] = 3.0  # return 12 (ends at t=3)
    batch = TensorDict(
        {"observation": torch.randn(2, T, 1), "next": {"done": done, "agents": {"reward": reward}}},
        [2, T],
    )
    rb.extend(batch)
    # order of last steps: env0 t=1 (2 -> D+), env1 t=3 (12 -> D+), env0 t=5 (2: tie -> D-)
    assert sorted(rb.positive.writer.returns()) == [2.0, 12.0]
    assert stored_returns(rb.negative) == [2.0] * 4
    assert rb._assembler.pending_lengths() == {1: 2}
    with pytest.raises(ValueError, match="environment dims"):
        rb.extend(batch[:1])


def test_flat_batch_with_trajectory_ids():
    a = episodes_batch([1.0], length=4)
    b = episodes_batch([5.0], length=4, start_obs=100.0)
    # env-major flattening of two envs, as collector_batch.reshape(-1) gives
    flat = torch.cat([a, b])
    flat["collector", "traj_ids"] = torch.tensor([0] * 4 + [1] * 4)
    rb = make_rb(positive=100, negative=100)
    rb.extend(flat)
    assert sorted(rb.positive.writer.returns()) == [1.0, 5.0]


def test_segments_routed_by_their_own_sum():
    rb = make_rb(positive=100, negative=100, segment_length=4)
    batch = episodes_batch([10.0], length=10)  # 1 per step: segments 4, 4, 2
    rb.extend(batch)
    assert rb._episodes_routed == 3
    # 4 -> D+; the second 4 ties R_low -> D-; the last 2-step segment (2) -> D-
    assert rb.positive.writer.returns() == [4.0]
    assert stored_returns(rb.negative) == [4.0] * 4 + [2.0] * 2


def test_segments_continue_across_batches():
    rb = make_rb(positive=100, negative=100, segment_length=4)
    batch = episodes_batch([12.0], length=12)
    rb.extend(batch[:3])
    rb.extend(batch[3:7])
    assert rb._episodes_routed == 1 and rb._assembler.pending_lengths() == {"flat": 3}


def test_team_return_reduction():
    batch = episodes_batch([3.0])
    batch["next", "agents", "reward"][:, 1] += 3.0 / 4  # agent 1 earns 6 in total
    mean_rb = make_rb(positive=100)
    mean_rb.extend(batch)
    assert mean_rb.positive.writer.returns() == [pytest.approx(4.0)]
    sum_rb = make_rb(positive=100, reward_reduction="sum")
    sum_rb.extend(batch)
    assert sum_rb.positive.writer.returns() == [pytest.approx(12.0)]


def test_team_reward_key():
    batch = episodes_batch([3.0])
    batch["next", "reward"] = batch["next", "agents", "reward"][:, 0]
    del batch["next", "agents"]
    rb = make_rb(reward_key=("next", "reward"))
    rb.extend(batch)
    assert rb.positive.writer.returns() == [pytest.approx(3.0)]


def test_all_transitions_reach_d():
    rb = make_rb()
    total = 0
    for i in range(7):
        batch = episodes_batch([float(i), float(-i)], length=3)
        rb.extend(batch)
        total += batch.numel()
    assert len(rb) == total == rb.write_count
    assert rb.sample().shape == (4,)


def test_bad_input_is_refused_and_changes_nothing():
    rb = make_rb()
    batch = episodes_batch([1.0, 2.0])
    batch["next", "agents", "reward"][3, 0] = float("nan")
    with pytest.raises(ValueError, match="Non-finite reward"):
        rb.extend(batch)
    assert len(rb) == 0 and rb._episodes_routed == 0
    with pytest.raises(KeyError, match="reward"):
        make_rb(reward_key=("next", "team_reward")).extend(episodes_batch([1.0]))
    with pytest.raises(ValueError, match="positive_capacity"):
        make_rb(positive=3).extend(episodes_batch([1.0]))
    with pytest.raises(ValueError, match="window"):
        make_rb(window=0)
    with pytest.raises(ValueError, match="reward_reduction"):
        make_rb(reward_reduction="max")


def test_empty_batch_is_a_no_op():
    rb = make_rb()
    assert rb.extend(episodes_batch([1.0])[:0]).numel() == 0
    assert len(rb) == 0


def test_variable_length_episodes_keep_storage_compact():
    torch.manual_seed(0)
    rb = make_rb(positive=20, negative=50, batch_size=64)
    for _ in range(60):
        length = int(torch.randint(1, 8, ()))
        rb.extend(episodes_batch([float(torch.randn(()))], length=length))
        n = len(rb.positive)
        assert n == len(rb.positive.writer) <= 20
        held = sorted(rb.positive.writer.returns())
        stored = rb.positive.storage[:n]["episode_return"]
        assert sorted(set(stored.tolist())) == sorted(set(held))
        sample = rb.positive.sample()
        assert set(sample["episode_return"].tolist()) <= set(held)


def _fill(rb, seed):
    g = torch.Generator().manual_seed(seed)
    for _ in range(6):
        rets = (torch.randn(3, generator=g) * 5).tolist()
        rb.extend(episodes_batch(rets, length=4)[: 4 * 3 - 2])  # leaves an unfinished tail


def _same_buffers(a, b):
    for x, y in ((a, b), (a.positive, b.positive), (a.negative, b.negative)):
        assert len(x) == len(y)
        assert (x.storage[: len(x)] == y.storage[: len(y)]).all()
    assert a.threshold == b.threshold
    assert list(a._returns) == list(b._returns)
    assert a._assembler.pending_lengths() == b._assembler.pending_lengths()


def test_state_dict_round_trip_resumes_identically():
    rb = make_rb(positive=12, negative=12, window=5, min_window_episodes=2)
    _fill(rb, 0)
    fresh = make_rb(positive=12, negative=12, window=5, min_window_episodes=2)
    fresh.load_state_dict(rb.state_dict())
    _same_buffers(rb, fresh)
    more = episodes_batch([3.0, 8.0, -1.0], length=4)
    rb.extend(more.clone())
    fresh.extend(more.clone())
    _same_buffers(rb, fresh)


def test_dumps_loads_round_trip(tmp_path):
    rb = make_rb(positive=12, negative=12, window=5, min_window_episodes=2)
    _fill(rb, 1)
    rb.dumps(tmp_path / "rb")
    fresh = make_rb(positive=12, negative=12, window=5, min_window_episodes=2)
    fresh.loads(tmp_path / "rb")
    _same_buffers(rb, fresh)
    more = episodes_batch([30.0, 8.0], length=4)
    rb.extend(more.clone())
    fresh.extend(more.clone())
    _same_buffers(rb, fresh)


def test_episode_spanning_many_batches_is_stitched_in_order():
    rb = make_rb(positive=100, negative=100)
    full = episodes_batch([5.0, 9.0], length=8)
    for start in range(0, 16, 3):  # 3-step batches: each episode spans 3 or 4 of them
        rb.extend(full[start : start + 3])
    assert sorted(rb.positive.writer.returns()) == [5.0, 9.0]
    obs = rb.positive.storage[: len(rb.positive)]["observation"].squeeze(-1)
    assert obs.tolist() == list(range(16))  # each episode whole, in time order


def test_estimator_keys_limit_what_d_plus_and_d_minus_keep():
    rb = make_rb(positive=100, negative=100, estimator_keys=["observation"])
    rb.extend(episodes_batch([1.0, 0.5]))
    for buffer in (rb.positive, rb.negative):
        keys = set(buffer.storage[: len(buffer)].keys(True, True)) - {"index"}  # TorchRL's own
        assert keys == {"observation", "episode_return"}
    assert ("next", "agents", "reward") in rb.storage[: len(rb)].keys(True, True)
    with pytest.raises(KeyError, match="estimator_keys"):
        make_rb(estimator_keys=["state"]).extend(episodes_batch([1.0]))
