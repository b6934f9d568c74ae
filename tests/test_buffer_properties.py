"""Du-PCB against a plain-Python model of the routing rule, on random batches (hypothesis)."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_pmic import DualProgressiveReplayBuffer

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

WINDOW, MIN_EPISODES = 5, 3


@st.composite
def collector_batches(draw):
    envs = draw(st.integers(1, 3))
    batches = []
    for _ in range(draw(st.integers(1, 5))):
        steps = draw(st.integers(0, 6))  # 0: an empty batch
        done = draw(st.lists(st.booleans(), min_size=envs * steps, max_size=envs * steps))
        reward = draw(st.lists(st.integers(-4, 4), min_size=envs * steps, max_size=envs * steps))
        batches.append(
            (torch.tensor(done).view(envs, steps), torch.tensor(reward, dtype=torch.float32).view(envs, steps))
        )
    return batches


def as_tensordict(done, reward):
    envs, steps = done.shape
    return TensorDict(
        {
            "next": {
                "done": done.unsqueeze(-1),
                "agents": {"reward": reward.view(envs, steps, 1, 1).expand(envs, steps, 2, 1).clone()},
            }
        },
        [envs, steps],
    )


def model_routing(batches):
    """The paper's rule, written plainly: returns (positive returns, negative returns, pending steps)."""
    envs = batches[0][0].shape[0]
    running = [0.0] * envs
    held = [0] * envs
    positive, negative, window = [], [], []
    for done, reward in batches:
        finished = []
        for t in range(done.shape[1]):
            for e in range(envs):
                running[e] += float(reward[e, t])
                held[e] += 1
                if done[e, t]:
                    finished.append(running[e])
                    running[e], held[e] = 0.0, 0
        for ret in finished:  # already in the order of their last step, then env
            threshold = min(positive) if positive else -math.inf
            if len(window) >= MIN_EPISODES:
                threshold = max(threshold, sum(window[-WINDOW:]) / len(window[-WINDOW:]))
            (positive if ret > threshold else negative).append(ret)
            window.append(ret)
    return sorted(positive), sorted(negative), sum(held)


@settings(max_examples=60, deadline=None)
@given(collector_batches())
def test_routing_matches_the_rule_and_loses_nothing(batches):
    rb = DualProgressiveReplayBuffer(
        storage=LazyTensorStorage(10_000),
        batch_size=4,
        positive_capacity=1000,
        negative_capacity=1000,
        window=WINDOW,
        min_window_episodes=MIN_EPISODES,
    )
    given_steps = 0
    for done, reward in batches:
        rb.extend(as_tensordict(done, reward))
        given_steps += done.numel()
    positive, negative, pending = model_routing(batches)
    assert len(rb) == given_steps  # every transition reaches D
    assert sorted(rb.positive.writer.returns()) == positive
    negative_returns = rb.negative.storage[: len(rb.negative)]["episode_return"].tolist() if len(rb.negative) else []
    # D- holds each negative episode's steps, each step tagged with its episode's return
    assert sorted(set(negative_returns)) == sorted(set(negative))
    assert len(rb.positive) + len(rb.negative) + pending == given_steps  # nothing lost
    assert sum(rb._assembler.pending_lengths().values()) == pending


@settings(max_examples=30, deadline=None)
@given(collector_batches(), st.sampled_from([float("nan"), float("inf"), -float("inf")]))
def test_non_finite_rewards_never_enter(batches, bad):
    rb = DualProgressiveReplayBuffer(storage=LazyTensorStorage(10_000), batch_size=4)
    non_empty = [batch for batch in batches if batch[0].numel()]
    assume(non_empty)
    done, reward = non_empty[0]
    reward = reward.clone()
    reward.view(-1)[0] = bad
    with pytest.raises(ValueError, match="Non-finite reward"):
        rb.extend(as_tensordict(done, reward))
    assert len(rb) == len(rb.positive) == len(rb.negative) == 0
