"""Du-PCB routing rules, stitching, segments and checkpoint round trips."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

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
        if len(x):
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


# ---------------------------------------------------------------- TorchRL's buffer contracts (test/rb)


def collector_batch(envs, T=8, seed=0):
    """``[envs, T]`` with 4-step episodes and random per-step rewards, as a collector hands them out."""
    g = torch.Generator().manual_seed(seed)
    done = torch.zeros(envs, T, 1, dtype=torch.bool)
    done[:, 3::4] = True
    reward = torch.randn(envs, T, 1, 1, generator=g).expand(envs, T, N_AGENTS, 1).clone()
    obs = torch.randn(envs, T, 1, generator=g)
    return TensorDict({"observation": obs, "next": {"done": done, "agents": {"reward": reward}}}, [envs, T])


def test_empty_resets_everything_pmic_keeps():
    rb = make_rb(positive=100, negative=100, window=3, min_window_episodes=1)
    rb.extend(collector_batch(2, T=6))  # two envs, a pending tail each
    assert len(rb.positive) and rb._assembler.pending_lengths()
    rb.empty()
    assert len(rb) == len(rb.positive) == len(rb.negative) == 0
    assert rb.threshold == -math.inf and math.isnan(rb.moving_mean_return)
    assert rb.routing_stats()["episodes_routed"] == 0 and rb._assembler.pending_lengths() == {}
    other = collector_batch(3, seed=1)  # another env shape: a new stream, as in a fresh buffer
    rb.extend(other)
    fresh = make_rb(positive=100, negative=100, window=3, min_window_episodes=1)
    fresh.extend(other)
    _same_buffers(rb, fresh)


def test_empty_restarts_the_warm_up():
    from torchrl_pmic import CLUB, MINE, PMICRewardTransform

    rb = make_rb(positive=100, negative=100)
    t = PMICRewardTransform(MINE(1, 1), CLUB(1, 1), state_key="observation", action_key="observation", warmup=8)
    rb.append_transform(t)
    rb.extend(episodes_batch([1.0, 2.0, 3.0]))
    assert t.active
    rb.empty()
    assert not t.active


def test_extend_without_routing_writes_d_alone():
    rb = make_rb(positive=100, negative=100)
    rb.extend(episodes_batch([1.0, 2.0])[:-1])  # one episode routed, the other 3 steps in
    routed = {
        "stats": rb.routing_stats(),
        "pending": rb._assembler.pending_lengths(),
        "positive": rb.positive.storage[: len(rb.positive)].clone(),
    }
    more = episodes_batch([5.0, 7.0], start_obs=100.0)
    index = rb.extend(more, route=False)
    assert index.tolist() == list(range(7, 15)) and len(rb) == 15
    assert "index" not in more.keys()  # the caller's batch is left as it was, as the routed extend leaves it
    assert rb.routing_stats() == routed["stats"] and rb._assembler.pending_lengths() == routed["pending"]
    assert (rb.positive.storage[: len(rb.positive)] == routed["positive"]).all() and len(rb.negative) == 0
    # what TorchRL's own extend writes to D, past the routing (as a compact resume refilled D before)
    reference = make_rb(positive=100, negative=100)
    reference.extend(episodes_batch([1.0, 2.0])[:-1])
    TensorDictReplayBuffer.extend(reference, more.clone())
    assert (rb.storage[:15] == reference.storage[:15]).all()
    # the routing goes on where it was: the pending episode ends with the next routed step
    rb.extend(episodes_batch([1.0, 2.0])[-1:])
    assert sorted(rb.positive.writer.returns()) == [1.0, 2.0]
    # a collector batch [envs, T] is written flat to a storage with ndim=1, as extend writes it
    rb.extend(torch.stack([more, more]), route=False)
    assert len(rb) == 32 and (rb.storage[16:24]["observation"] == more["observation"]).all()


def test_add_routes_step_by_step_as_extend_routes_the_batch():
    batch = episodes_batch([3.0, 1.0, 5.0, 2.0])
    by_step, at_once = make_rb(positive=8, negative=8), make_rb(positive=8, negative=8)
    for t in range(len(batch)):
        assert by_step.add(batch[t]) == t
    at_once.extend(batch)
    _same_buffers(by_step, at_once)
    assert sorted(by_step.positive.writer.returns()) == [3.0, 5.0] and len(by_step.negative) == 8
    with pytest.raises(ValueError, match="add takes one transition.*pass batches to extend"):
        by_step.add(batch[:2])


def test_add_with_trajectory_ids_routes_interleaved_envs():
    a, b = episodes_batch([1.0]), episodes_batch([5.0], start_obs=100.0)
    a["collector", "traj_ids"] = torch.zeros(4, dtype=torch.long)
    b["collector", "traj_ids"] = torch.ones(4, dtype=torch.long)
    rb = make_rb(positive=100, negative=100)
    for t in range(4):  # the two envs' steps alternate
        rb.add(a[t])
        rb.add(b[t])
    assert sorted(rb.positive.writer.returns()) == [1.0, 5.0]
    obs = rb.positive.storage[: len(rb.positive)]["observation"].squeeze(-1).tolist()
    assert obs == [0.0, 1.0, 2.0, 3.0, 100.0, 101.0, 102.0, 103.0]  # each episode whole, in order


@pytest.mark.parametrize("moment", ["before_any_episode_ends", "every_episode_in_d_plus", "both_filled"])
def test_dumps_loads_at_any_moment(tmp_path, moment):
    rb = make_rb(positive=100, negative=100)
    if moment == "before_any_episode_ends":
        rb.extend(episodes_batch([1.0])[:3])  # D+ and D- empty, a tail pending
    elif moment == "every_episode_in_d_plus":
        rb.extend(episodes_batch([1.0, 2.0, 3.0])[:-1])  # rising returns: D- empty
    else:
        _fill(rb, 2)
    rb.dumps(tmp_path / "rb")
    fresh = make_rb(positive=100, negative=100)
    fresh.extend(episodes_batch([9.0, 0.0]))  # loads replaces whatever it held
    fresh.loads(tmp_path / "rb")
    _same_buffers(rb, fresh)
    assert rb.negative.write_count == fresh.negative.write_count
    more = episodes_batch([30.0, -8.0, 4.0], length=4)
    rb.extend(more.clone())
    fresh.extend(more.clone())
    _same_buffers(rb, fresh)


def test_dumps_loads_with_the_transform_appended(tmp_path):
    from torchrl_pmic import CLUB, MINE, PMICRewardTransform

    def build(seed):
        torch.manual_seed(seed)
        rb = make_rb(positive=12, negative=12)
        t = PMICRewardTransform(MINE(1, 1), CLUB(1, 1), state_key="observation", action_key="observation", warmup=0)
        rb.append_transform(t)
        return rb, t

    rb, t = build(0)
    _fill(rb, 3)
    rb.dumps(tmp_path / "rb")
    assert (tmp_path / "rb" / "transform.t").exists()  # the dump holds the estimators' weights
    fresh, fresh_t = build(1)  # other weights, which loads overwrites
    assert not torch.equal(fresh_t.mine.state_encoder[0].weight, t.mine.state_encoder[0].weight)
    fresh.loads(tmp_path / "rb")
    _same_buffers(rb, fresh)
    for name, value in t.state_dict().items():
        assert torch.equal(fresh_t.state_dict()[name], value), name
    torch.manual_seed(5)
    first = rb.sample()
    torch.manual_seed(5)
    second = fresh.sample()
    assert (first == second).all()  # the same shaped batch: same data, same estimators
    bare = make_rb(positive=12, negative=12)  # a buffer without the transform cannot take the dump
    with pytest.raises(RuntimeError, match=r"Unexpected key\(s\).*mine"):
        bare.loads(tmp_path / "rb")


def test_two_dim_storage_keeps_collector_batches_as_they_come():
    from torchrl.data import SliceSampler

    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(64, ndim=2),
        sampler=SliceSampler(num_slices=2, traj_key="episode", strict_length=False),
        batch_size=8,
        positive_capacity=100,
        negative_capacity=100,
    )
    flat = make_rb(positive=100, negative=100)
    for seed in range(2):
        batch = collector_batch(4, seed=seed)
        batch["episode"] = torch.arange(4).unsqueeze(-1).expand(4, 8).clone() + 4 * seed
        rb.extend(batch)
        flat.extend(batch)
    assert rb.storage.shape == (16, 4) and len(rb) == 64  # TorchRL's layout: [time, envs], extended along time
    for x, y in ((rb.positive, flat.positive), (rb.negative, flat.negative)):  # the same routing
        assert (x.storage[: len(x)] == y.storage[: len(y)]).all()
    assert rb.sample().shape == (8,)
    with pytest.raises(ValueError, match=r"ndim=2, so DualProgressiveReplayBuffer.extend takes \[envs, T\]"):
        rb.extend(episodes_batch([1.0]))
    with pytest.raises(ValueError, match="ndim=2 cannot hold"):
        rb.add(episodes_batch([1.0])[0])


def test_other_storage_dims_are_refused_at_construction():
    with pytest.raises(
        ValueError, match=r"flat transitions \(a storage with ndim=1\).*got a LazyTensorStorage with ndim=3"
    ):
        DualProgressiveReplayBuffer(storage=LazyTensorStorage(64, ndim=3))


DEVICES = ["cpu", "auto"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("device", DEVICES)
def test_side_buffers_follow_the_device_of_d(device):
    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(100, device=device), positive_capacity=20, negative_capacity=20
    )
    assert rb.positive.storage.device == rb.negative.storage.device == rb.storage.device
    data = episodes_batch([3.0, 1.0, 2.0])  # one episode to D+, two to D-
    rb.extend(data.to(device) if device == "cuda" else data)
    for side in (rb, rb.positive, rb.negative):
        stored = side.storage[: len(side)]["observation"]
        assert stored.device.type == ("cpu" if device == "auto" else device)
