"""The examples build PMIC's parts in their own lines; ``build_replay_and_pmic`` builds them in one
call for the scripts without an example's loop (benchmarks, tests). From the same seed both must
draw the same networks, in the same order, or those scripts measure another run than the examples'."""

import pytest
import torch
from example_runs import run_example
from omegaconf import OmegaConf

from torchrl_pmic.experiments.checkpoint import latest_checkpoint, read_state
from torchrl_pmic.experiments.environments import make_envs
from torchrl_pmic.experiments.maddpg import build_maddpg
from torchrl_pmic.experiments.masac import build_masac
from torchrl_pmic.experiments.pmic import build_replay_and_pmic
from torchrl_pmic.experiments.qmix import ACTION_ONE_HOT, build_qmix

pytest.importorskip("hydra")
pytest.importorskip("vmas")


def build_as_the_package_does(example: str, cfg):
    """``{checkpoint key: module}`` of the algorithm's loss and PMIC's loss, built by the package's builders."""
    torch.manual_seed(cfg.seed)
    if example == "qmix_pmic":
        env, _ = make_envs(cfg, continuous_actions=False)
        algorithm = build_qmix(env, cfg)
        keys = dict(
            action_key=ACTION_ONE_HOT,
            reward_key=("next", "reward"),
            action_sizes=[algorithm.n_actions] * cfg.env.n_agents,
        )
    else:
        env, _ = make_envs(cfg)
        algorithm = {"maddpg_pmic": build_maddpg, "masac_pmic": build_masac}[example](env, cfg)
        keys = {}
    _, pmic = build_replay_and_pmic(env, cfg, **keys)
    return {"loss": algorithm.loss, "mi_loss": pmic.mi_loss}


@pytest.mark.parametrize("example", ["maddpg_pmic", "qmix_pmic", "masac_pmic"])
def test_an_example_builds_the_networks_build_replay_and_pmic_builds(tmp_path, example):
    # no update before the end (train.warmup_frames past it): the checkpoint holds the networks as built
    # (and DualMILoss's moving average still NaN, as before its first batch)
    _, run_dir = run_example(tmp_path, example, "total_frames=400", "train.warmup_frames=1000000")
    state = read_state(latest_checkpoint(run_dir))
    built = build_as_the_package_does(example, OmegaConf.create(state["config"]))
    for key, module in built.items():
        parameters = module.state_dict()
        assert parameters.keys() == state[key].keys(), key
        for name, value in parameters.items():
            torch.testing.assert_close(value, state[key][name], rtol=0, atol=0, equal_nan=True, msg=f"{key}.{name}")
