"""The mechanism's logs are reports: they draw no random number, change no state training reads, and measure
what they say (the noise added to MADDPG's actions, the greedy share of QMIX's, the estimates' quantiles)."""

import torch
from example_runs import example_module as example
from omegaconf import OmegaConf

from torchrl_pmic.envs import make_env
from torchrl_pmic.experiments.config import MADDPGExperimentConfig
from torchrl_pmic.experiments.mechanism import action_determinism, estimate_quantiles, greedy_share


def _state(modules) -> list[torch.Tensor]:
    return [value.clone() for module in modules for value in module.state_dict().values()]


def test_action_determinism_measures_the_noise_and_draws_no_random_number():
    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    env = make_env("vmas_simple_spread", num_envs=8)
    torch.manual_seed(0)
    policy, policy_explore, *_ = example("maddpg_pmic").make_maddpg(env, cfg)
    data = env.rollout(5, policy_explore, break_when_any_done=False)
    executed = data["agents", "action"].clone()
    rng, noise_state = torch.get_rng_state(), _state([policy_explore])
    record = action_determinism(policy, data)
    assert torch.equal(torch.get_rng_state(), rng)  # no draw: the seeded run goes on as without it
    assert all(torch.equal(a, b) for a, b in zip(noise_state, _state([policy_explore])))
    assert torch.equal(data["agents", "action"], executed)  # the batch D receives is untouched
    own = policy(data.select(("agents", "observation")).clone())["agents", "action"]
    expected_gap = (own - executed).abs().mean()
    torch.testing.assert_close(record["train/actor_action_gap"], expected_gap)
    assert float(record["train/actor_action_gap"]) > 0  # OU noise at its initial scale was added
    torch.testing.assert_close(record["train/action_spread"], executed.reshape(-1, 3, 2).std(0).mean())
    noiseless = data.clone().set(("agents", "action"), own)
    assert float(action_determinism(policy, noiseless)["train/actor_action_gap"]) == 0.0


def test_greedy_share_counts_the_argmax_actions_over_the_allowed_ones():
    from tensordict import TensorDict

    values = torch.tensor([[[3.0, 1.0, 2.0]], [[3.0, 1.0, 2.0]]])  # [2 frames, 1 agent, 3 actions]
    data = TensorDict({"agents": {"action": torch.tensor([[0], [2]]), "action_value": values}}, [2])
    assert float(greedy_share(data)["train/greedy_share"]) == 0.5  # frame 0 took the argmax, frame 1 did not
    data["agents", "action_mask"] = torch.tensor([[[False, True, True]]] * 2)  # action 0 not allowed: 2 is greedy
    data["agents", "action"] = torch.tensor([[2], [2]])
    assert float(greedy_share(data)["train/greedy_share"]) == 1.0  # without the mask: 0.0
    data["agents", "action_one_hot"] = torch.nn.functional.one_hot(data["agents", "action"], 3)
    assert float(greedy_share(data, ("agents", "action_one_hot"))["train/greedy_share"]) == 1.0


def test_estimate_quantiles_report_the_bonus_estimates_without_touching_the_transform():
    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.pmic.positive_capacity, cfg.pmic.weights = 50, "reward_units"  # running scales that a call would move
    env = make_env("vmas_simple_spread", num_envs=16)
    torch.manual_seed(0)
    replay, pmic = example("maddpg_pmic").make_replay_and_pmic(env, cfg)
    replay.extend(env.rollout(25, break_when_any_done=False).reshape(-1))
    assert estimate_quantiles(pmic, replay.sample(64)).keys() == {
        f"{name}_batch_q{q}" for name in ("mine", "club") for q in ("05", "50", "95")
    }  # before the estimators' first step: no D+ or D- batch yet
    pmic.estimator_step()
    batch = replay.sample(64)
    rng, scales = torch.get_rng_state(), _state([pmic.transform])
    record = estimate_quantiles(pmic, batch)
    assert torch.equal(torch.get_rng_state(), rng)
    assert all(torch.equal(a, b) for a, b in zip(scales, _state([pmic.transform])))  # running RMS unmoved
    mine = pmic.transform.estimates(batch)["mine"]
    torch.testing.assert_close(record["mine_batch_q50"], mine.quantile(0.5))
    club_negative = pmic.transform.estimates(pmic.last_drawn["negative"])["club"]
    torch.testing.assert_close(record["club_negative_q95"], club_negative.quantile(0.95))
    assert {"mine_positive_q05", "club_negative_q05"} <= record.keys()
    pmic.transform.beta = 0.0  # a weight of 0: its estimator is not reported
    assert not any(key.startswith("club") for key in estimate_quantiles(pmic, batch))
