"""The examples' builders (``make_maddpg``, ``make_qmix``, ``make_masac``, ``make_replay_and_pmic``): the
one place the algorithms' and PMIC's parts are built. The benchmarks and tests that need those parts load
them from the example's file (``example_runs.example_module``); from the same seed they must draw the networks the
example's run starts with, in the same order, or those scripts measure another run than the examples'."""

import pytest
import torch
from example_runs import example_module as example
from example_runs import run_example
from omegaconf import OmegaConf

from torchrl_pmic.experiments.checkpoint import latest_checkpoint, read_state
from torchrl_pmic.experiments.environments import make_envs


def build_as_the_example_does(name: str, cfg) -> dict:
    """``{checkpoint key: module}`` of the algorithm's loss and PMIC's loss, from the example's builders
    called as its ``main()`` calls them."""
    torch.manual_seed(cfg.seed)
    module = example(name)
    env, _ = make_envs(cfg, continuous_actions=False) if name == "qmix_pmic" else make_envs(cfg)
    make_algorithm = {"maddpg_pmic": "make_maddpg", "qmix_pmic": "make_qmix", "masac_pmic": "make_masac"}[name]
    parts = getattr(module, make_algorithm)(env, cfg)
    loss_module = parts[1] if name == "masac_pmic" else parts[2]
    _, pmic = module.make_replay_and_pmic(env, cfg)
    return {"loss": loss_module, "mi_loss": pmic.mi_loss}


@pytest.mark.parametrize("name", ["maddpg_pmic", "qmix_pmic", "masac_pmic"])
def test_the_builders_draw_the_networks_the_examples_run_starts_with(tmp_path, name):
    pytest.importorskip("hydra")
    pytest.importorskip("vmas")
    # no update before the end (train.warmup_frames past it): the checkpoint holds the networks as built
    # (and DualMILoss's moving average still NaN, as before its first batch)
    _, run_dir = run_example(tmp_path, name, "total_frames=400", "train.warmup_frames=1000000")
    state = read_state(latest_checkpoint(run_dir))
    built = build_as_the_example_does(name, OmegaConf.create(state["config"]))
    for key, module in built.items():
        parameters = module.state_dict()
        assert parameters.keys() == state[key].keys(), key
        for parameter, value in parameters.items():
            torch.testing.assert_close(
                value, state[key][parameter], rtol=0, atol=0, equal_nan=True, msg=f"{key}.{parameter}"
            )


def test_the_builders_return_torchrls_stock_parts():
    pytest.importorskip("hydra")
    pytest.importorskip("vmas")
    from torchrl_pmic.envs import make_env
    from torchrl_pmic.experiments.config import MADDPGExperimentConfig, MASACExperimentConfig, QMIXExperimentConfig

    env = make_env("vmas_simple_spread", num_envs=2)
    policy, policy_explore, loss_module, target_updater, actor_optim, critic_optim = example("maddpg_pmic").make_maddpg(
        env, OmegaConf.structured(MADDPGExperimentConfig)
    )
    assert (type(loss_module).__name__, type(target_updater).__name__) == ("DDPGLoss", "SoftUpdate")
    assert type(policy_explore[-1]).__name__ == "OrnsteinUhlenbeckProcessModule" and policy_explore[0] is policy
    assert {id(p) for p in actor_optim.param_groups[0]["params"]} == {
        id(p) for p in loss_module.actor_network_params.values(True, True)
    }
    _, policy_explore, loss_module, _, _ = example("qmix_pmic").make_qmix(
        make_env("vmas_simple_spread", num_envs=2, continuous_actions=False), OmegaConf.structured(QMIXExperimentConfig)
    )
    assert type(loss_module).__name__ == "QMixerLoss" and type(policy_explore[1]).__name__ == "EGreedyModule"
    *_, alpha_optim = example("masac_pmic").make_masac(env, OmegaConf.structured(MASACExperimentConfig))
    assert alpha_optim is not None
    replay, pmic = example("maddpg_pmic").make_replay_and_pmic(env, OmegaConf.structured(MADDPGExperimentConfig))
    assert (type(replay).__name__, type(pmic.mi_loss).__name__, pmic.replay is replay) == (
        "DualProgressiveReplayBuffer",
        "DualMILoss",
        True,
    )
