"""pmic.overlap: the estimators' next step in a second thread during the algorithm's update.

The loop with it must give the sequential loop's results bit for bit wherever the update draws
no random numbers (MADDPG, QMIX), leave TorchRL's process-wide modes alone, and let no step run
past the loop.
"""

from __future__ import annotations

import threading
import time

import pytest
import torch
from omegaconf import OmegaConf
from tensordict.nn import InteractionType
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type

from torchrl_pmic.experiments.config import (
    MADDPGExperimentConfig,
    MASACExperimentConfig,
    QMIXExperimentConfig,
    check_config,
)
from torchrl_pmic.experiments.environments import make_envs
from torchrl_pmic.experiments.maddpg import build_maddpg
from torchrl_pmic.experiments.masac import build_masac
from torchrl_pmic.experiments.pmic import build_replay_and_pmic, update_batches
from torchrl_pmic.experiments.qmix import ACTION_ONE_HOT, build_qmix, with_team_reward


def _cfg(schema, **pmic):
    cfg = OmegaConf.structured(schema)
    cfg.env.num_envs = 8
    cfg.train.batch_size, cfg.pmic.batch_size, cfg.pmic.warmup_transitions = 128, 128, 0
    cfg.pmic.positive_capacity = cfg.pmic.negative_capacity = 100
    cfg.train.replay_size = 2000
    for key, value in pmic.items():
        OmegaConf.update(cfg, f"pmic.{key}", value)
    return cfg


def _setup(algorithm: str, cfg):
    """The algorithm, D with D+/D- filled by two rollouts of its exploring policy, and PMIC."""
    torch.manual_seed(0)
    if algorithm == "qmix":
        env, _ = make_envs(cfg, continuous_actions=False)
        agent = build_qmix(env, cfg)
        replay, pmic = build_replay_and_pmic(
            env, cfg, action_key=ACTION_ONE_HOT, reward_key=("next", "reward"), action_sizes=[agent.n_actions] * 3
        )
        policy = agent.policy_explore
    else:
        env, _ = make_envs(cfg)
        agent = build_maddpg(env, cfg) if algorithm == "maddpg" else build_masac(env, cfg)
        replay, pmic = build_replay_and_pmic(env, cfg)
        policy = agent.policy_explore if algorithm == "maddpg" else agent.policy
    for _ in range(2):
        data = env.rollout(cfg.env.max_steps, policy, break_when_any_done=False)
        replay.extend((with_team_reward(data) if algorithm == "qmix" else data).reshape(-1))
    return agent, replay, pmic


def _train(agent, replay, pmic, updates: int, loop: str) -> list[dict]:
    records = []
    if loop == "former":  # the examples' loop before update_batches
        for update in range(1, updates + 1):
            record = pmic.estimator_step() if pmic.due(update) else {}
            batch = replay.sample()
            record.update(agent.update(batch))
            record["pmic_bonus"] = pmic.bonus(batch)
            records.append(record)
        return records
    for batch, record in update_batches(replay, pmic, updates, first_update=1):
        record.update(agent.update(batch))
        records.append(record)
    return records


def _state(agent, pmic) -> dict:
    return {
        **{f"loss.{k}": v for k, v in agent.loss.state_dict().items()},
        **{f"mi_loss.{k}": v for k, v in pmic.mi_loss.state_dict().items()},
        "mi_optim": pmic.optimizer.state_dict()["state"],
    }


def _assert_equal(a, b, where=""):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_equal(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b) or (a.isnan().all() and b.isnan().all()), where
    else:
        assert a == b, where


@pytest.mark.parametrize(
    "algorithm, pmic_options",
    [
        ("maddpg", {}),
        ("maddpg", {"mine.marginals": 1, "estimator_interval": 2}),  # MINE's random marginals in the worker
        ("qmix", {}),
    ],
)
def test_the_overlapped_loop_gives_the_sequential_results_bit_for_bit(algorithm, pmic_options):
    schema = QMIXExperimentConfig if algorithm == "qmix" else MADDPGExperimentConfig
    runs = {}
    for loop, overlap in (("former", False), ("sequential", False), ("overlap", True)):
        agent, replay, pmic = _setup(algorithm, _cfg(schema, overlap=overlap, **pmic_options))
        records = _train(agent, replay, pmic, 5, loop)
        runs[loop] = (records, _state(agent, pmic), torch.get_rng_state())
    former, sequential, overlap = runs["former"], runs["sequential"], runs["overlap"]
    trained = [set(record) >= {"loss_mine", "loss_club"} for record in former[0]]
    assert trained == ([False, True] * 3)[:5] if pmic_options.get("estimator_interval") == 2 else [True] * 5
    for other in (sequential, overlap):
        for a, b in zip(former[0], other[0]):
            _assert_equal({k: v.detach() if isinstance(v, torch.Tensor) else v for k, v in a.items()}, dict(b))
        _assert_equal(former[1], other[1])
        assert torch.equal(former[2], other[2])  # the same random numbers drawn


def test_maddpg_and_qmix_updates_draw_no_random_numbers_and_masac_s_does():
    """Why the overlap is exact for MADDPG and QMIX, and off by default for MASAC."""
    for algorithm, schema in (("maddpg", MADDPGExperimentConfig), ("qmix", QMIXExperimentConfig)):
        agent, replay, _ = _setup(algorithm, _cfg(schema))
        batch = replay.sample()
        before = torch.get_rng_state()
        agent.update(batch)
        assert torch.equal(torch.get_rng_state(), before), algorithm
    agent, replay, _ = _setup("masac", _cfg(MASACExperimentConfig))
    batch = replay.sample()
    before = torch.get_rng_state()
    agent.update(batch)
    assert not torch.equal(torch.get_rng_state(), before)


def test_the_worker_s_losses_are_the_loss_module_s_and_leave_the_exploration_type_alone():
    _, replay, pmic = _setup("maddpg", _cfg(MADDPGExperimentConfig))
    seen = []
    hook = pmic.mi_loss.mine_loss.mine.register_forward_hook(lambda *_: seen.append(exploration_type()))
    batches = pmic._estimator_batches()
    with set_exploration_type(ExplorationType.RANDOM):
        in_worker = pmic._losses_in_worker(batches)
        assert seen == [InteractionType.RANDOM]  # TorchRL's forward wrapper would have set DETERMINISTIC
        through_module = pmic.mi_loss(batches)
    hook.remove()
    assert seen[-1] == InteractionType.DETERMINISTIC
    assert sorted(in_worker.keys()) == sorted(through_module.keys())
    for key in in_worker.keys():
        assert torch.equal(in_worker[key], through_module[key]), key


def test_no_step_runs_past_a_loop_left_early_and_a_failed_step_is_raised():
    _, replay, pmic = _setup("maddpg", _cfg(MADDPGExperimentConfig))
    train, finished = pmic._train, threading.Event()

    def slow_train(out):
        time.sleep(0.3)
        result = train(out)
        finished.set()
        return result

    pmic._train = slow_train
    batches = pmic.update_batches(3, first_update=1)
    next(batches)  # the first step ran here (sequentially); the second is now in the worker
    finished.clear()
    batches.close()
    assert finished.is_set()

    def failing_in_worker(out):
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("estimator step failed")
        return train(out)

    pmic._train = failing_in_worker
    with pytest.raises(RuntimeError, match="estimator step failed"):  # where the loop waits for it
        for _ in pmic.update_batches(3, first_update=1):
            pass
    batches = pmic.update_batches(3, first_update=1)
    next(batches)
    with pytest.raises(RuntimeError, match="estimator step failed"):  # a loop left early: not lost
        batches.close()


def test_overlap_is_on_for_maddpg_and_qmix_off_for_masac_and_masac_refuses_it_with_random_marginals():
    assert OmegaConf.structured(MADDPGExperimentConfig).pmic.overlap
    assert OmegaConf.structured(QMIXExperimentConfig).pmic.overlap
    cfg = OmegaConf.structured(MASACExperimentConfig)
    assert not cfg.pmic.overlap
    cfg.pmic.overlap = True
    check_config(cfg)  # all pairs: MINE draws nothing in the worker
    cfg.pmic.mine.marginals = 4
    with pytest.raises(ValueError, match=r"pmic.overlap=true needs pmic.mine.marginals=null with MASAC"):
        check_config(cfg)
    cfg.pmic.overlap = False
    check_config(cfg)
