"""torchrl_pmic.envs: the key contract every environment keeps."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torchrl.envs import check_env_specs

from torchrl_pmic.envs import ENVS, EPISODE_METRICS, env_factory, episode_metrics, make_env, make_vmas_env

pytest.importorskip("vmas")


@pytest.mark.parametrize(
    "name, num_envs", [("vmas_simple_spread", 4), ("mpe2_simple_spread", 1), ("mpe2_simple_spread", 2)]
)
def test_group_keys_specs_and_truncation(name, num_envs):
    if name.startswith("mpe2"):
        pytest.importorskip("mpe2")
    env = make_env(name, num_envs=num_envs, n_agents=3, max_steps=5)
    check_env_specs(env)
    rollout = env.rollout(12, break_when_any_done=False)
    batch = () if num_envs == 1 else (num_envs,)
    for key in ("observation", "action"):
        assert rollout["agents", key].shape[: len(batch) + 2] == (*batch, 12, 3)
    assert rollout["next", "agents", "reward"].shape == (*batch, 12, 3, 1)
    for flag in ("done", "terminated", "truncated"):
        group = rollout["next", "agents", flag]
        assert group.shape == (*batch, 12, 3, 1)
        assert torch.equal(group, rollout["next", flag].unsqueeze(-2).expand_as(group))
    # the time limit is a truncation, never a termination: TD targets bootstrap through it
    done_at = rollout["next", "done"].squeeze(-1)
    assert done_at[..., 4].all() and done_at[..., 9].all()
    assert not rollout["next", "terminated"].any()


def test_unknown_env_is_refused_with_the_known_names():
    with pytest.raises(ValueError, match="registered ones are .*vmas_simple_spread.*'module:function'"):
        make_env("no_such_env")
    assert {"vmas_simple_spread", "mpe2_simple_spread"} <= set(ENVS)


# ---------------------------------------------------------------- a factory of the user's own
# Named "test_envs:<function>": this module, importable as test_envs where pytest runs it (and in
# the example's process below, with tests/ on PYTHONPATH), as a user's own module would be.
def user_task(*, num_envs, seed, device, n_agents=2, max_steps=10, **scenario):
    """A factory outside the package: VMAS's simple_spread with two agents by default."""
    return make_vmas_env(
        "simple_spread", num_envs=num_envs, seed=seed, device=device, n_agents=n_agents, max_steps=max_steps, **scenario
    )


def returns_a_dict(**kwargs):
    return {"agents": {}}


def env_with_a_group_per_agent(*, num_envs, seed, device, n_agents=2, **kwargs):
    from torchrl.envs.libs.vmas import VmasEnv
    from torchrl.envs.utils import MarlGroupMapType

    return VmasEnv(
        "simple_spread",
        num_envs=num_envs,
        seed=seed,
        device=device,
        n_agents=n_agents,
        group_map=MarlGroupMapType.ONE_GROUP_PER_AGENT,
    )


NOT_A_FUNCTION = 3


def test_a_factory_of_the_users_own_is_named_by_module_and_function():
    assert env_factory("test_envs:user_task") is user_task
    env = make_env("test_envs:user_task", num_envs=3, n_agents=2, max_steps=4)
    rollout = env.rollout(4, break_when_any_done=False)
    assert rollout["agents", "action"].shape[:3] == (3, 4, 2)
    assert rollout["next", "truncated"][:, -1].all()
    assert episode_metrics("test_envs:user_task") is None  # registered with none
    assert "test_envs:user_task" not in ENVS  # nothing in the package changed


def test_the_package_s_task_factories_keep_their_names_once_their_submodules_are_imported():
    import importlib
    import types

    import torchrl_pmic.envs as envs

    for task in ("cooperative_navigation", "predator_prey", "wildlife_rescue"):
        importlib.import_module(f"torchrl_pmic.envs.{task}")
        assert env_factory(f"torchrl_pmic.envs:make_{task}") is ENVS[task]
        assert isinstance(getattr(envs, task), types.ModuleType)
    assert episode_metrics("torchrl_pmic.envs:make_wildlife_rescue") is EPISODE_METRICS["wildlife_rescue"]
    with pytest.raises(
        ValueError, match="wildlife_rescue is not a function that builds an env but a value of type module"
    ):
        env_factory("torchrl_pmic.envs:wildlife_rescue")


def test_a_registered_factory_named_by_its_module_keeps_its_metrics(monkeypatch):
    # a factory of the test module's own, registered with metrics
    monkeypatch.setitem(ENVS, "registered_user_task", user_task)
    monkeypatch.setitem(EPISODE_METRICS, "registered_user_task", user_task_metrics)
    assert env_factory("test_envs:user_task") is ENVS["registered_user_task"]
    assert episode_metrics("test_envs:user_task") is episode_metrics("registered_user_task") is user_task_metrics


def user_task_metrics(rollout):
    return {"steps": float(rollout.numel())}


@pytest.mark.parametrize(
    "name, message",
    [
        (
            "no_such_module_x:make_env",
            "'no_such_module_x:make_env': cannot import no_such_module_x "
            "(ModuleNotFoundError: No module named 'no_such_module_x')",
        ),
        ("test_envs:no_such_factory", "'test_envs:no_such_factory': the module test_envs has no no_such_factory"),
        ("test_envs:user_task.nested", "'test_envs:user_task.nested': the module test_envs.user_task has no nested"),
        (
            "test_envs:NOT_A_FUNCTION",
            "'test_envs:NOT_A_FUNCTION': NOT_A_FUNCTION is not a function that builds an env but a value of type int",
        ),
        (":make_env", "':make_env': a factory is named as 'module:function', e.g. 'my_pkg.envs:make_env'"),
        ("test_envs:", "'test_envs:': a factory is named as 'module:function'"),
        (
            "test_envs:returns_a_dict",
            "'test_envs:returns_a_dict' returned a dict, expected a TorchRL env (torchrl.envs.EnvBase)",
        ),
        (
            "test_envs:env_with_a_group_per_agent",
            "'test_envs:env_with_a_group_per_agent' returned an env without ('agents', 'observation') "
            "in its full_observation_spec (it has [",
        ),
    ],
)
def test_a_factory_that_cannot_be_imported_or_builds_the_wrong_thing_is_refused_in_one_line(name, message):
    with pytest.raises(ValueError) as refused:
        make_env(name, num_envs=2)
    assert str(refused.value).startswith(message)
    assert "\n" not in str(refused.value)


def test_the_config_check_refuses_a_factory_that_cannot_be_imported_before_anything_runs():
    from omegaconf import OmegaConf

    from torchrl_pmic.experiments.config import MADDPGExperimentConfig, check_config

    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.env.name = "test_envs:user_task"
    check_config(cfg)
    cfg.env.name = "test_envs:no_such_factory"
    with pytest.raises(
        ValueError, match="^env.name: 'test_envs:no_such_factory': the module test_envs has no no_such_factory$"
    ):
        check_config(cfg)
    cfg.env.name = "no_such_env"
    with pytest.raises(ValueError, match="^env.name: unknown environment 'no_such_env': the registered ones are "):
        check_config(cfg)


def test_an_example_trains_on_a_task_of_the_users_own_with_its_own_config_folder(tmp_path):
    pytest.importorskip("hydra")
    from example_runs import ROOT, TINY, summary

    tests = Path(__file__).resolve().parent
    (tmp_path / "my_conf" / "env").mkdir(parents=True)
    (tmp_path / "my_conf" / "env" / "my_task.yaml").write_text(
        "# @package _global_\nenv:\n  name: test_envs:user_task\n  n_agents: 2\n  max_steps: 25\n"
    )
    run_dir = tmp_path / "run"
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "maddpg_pmic.py"),
            "--config-dir",
            str(tmp_path / "my_conf"),
            "env=my_task",
            *TINY,
            "total_frames=800",
            f"hydra.run.dir={run_dir}",
        ],
        capture_output=True,
        text=True,
        env={
            **os.environ,
            "OMP_NUM_THREADS": "1",
            "PYTHONPATH": os.pathsep.join(filter(None, [str(tests), os.environ.get("PYTHONPATH")])),
        },
        timeout=300,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert summary(result)["frames"] == "800"
    saved = (run_dir / ".hydra" / "config.yaml").read_text()
    assert "name: test_envs:user_task" in saved and "n_agents: 2" in saved
