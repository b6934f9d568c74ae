"""The environment checks that run before anything trains (issue 50, section 3).

What would otherwise pass the old check and break later (a plain ``VmasEnv`` without the group's
done flags: 69 lines of traceback in the first update, ``logs/`` left behind), a factory without
a ``seed`` keyword, a device torch cannot use, and the schemas Hydra offered as config choices
(``env=env_schema`` ran the default task): each is refused by the example in one ``error:``
line, exit status 1, before the run writes anything, so that no run folder is left.
"""

import os
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.objectives import LossModule

from torchrl_pmic.envs import (
    ENVS,
    GroupDoneTransform,
    check_device,
    check_env_contract,
    make_env,
    make_vmas_env,
)
from torchrl_pmic.experiments.config import MADDPGExperimentConfig, MASACExperimentConfig, QMIXExperimentConfig
from torchrl_pmic.experiments.environments import make_envs

pytest.importorskip("vmas")

PLAIN_VMAS = ["env.name=torchrl.envs.libs.vmas:VmasEnv", "+env.kwargs.scenario=simple_spread"]


# ---------------------------------------------------------------- factories, named "test_env_checks:<function>"
def plain_vmas(*, num_envs, seed, device, n_agents=3, max_steps=25, **kwargs):
    """A VmasEnv as VMAS gives it: root done flags only."""
    from torchrl.envs.libs.vmas import VmasEnv

    return VmasEnv("simple_spread", num_envs=num_envs, seed=seed, device=device, n_agents=n_agents, **kwargs)


def plain_vmas_with_group_flags(*, num_envs, seed, device, n_agents=3, max_steps=25, group_n_agents=None, **kwargs):
    """The fix the refusal gives: the same env with GroupDoneTransform appended."""
    env = plain_vmas(num_envs=num_envs, seed=seed, device=device, n_agents=n_agents, **kwargs)
    return env.append_transform(GroupDoneTransform("agents", n_agents=group_n_agents or n_agents))


def factory_without_seed(*, num_envs, device, n_agents=3, max_steps=25):
    return make_vmas_env(
        "simple_spread", num_envs=num_envs, seed=0, device=device, n_agents=n_agents, max_steps=max_steps
    )


def factory_without_n_agents(*, num_envs, seed, device, max_steps=25):
    return make_vmas_env("simple_spread", num_envs=num_envs, seed=seed, device=device, n_agents=3, max_steps=max_steps)


def continuous_only(*, num_envs, seed, device, n_agents=3, max_steps=25):
    """A factory with no continuous_actions keyword: no discrete variant for QMIX."""
    return make_vmas_env(
        "simple_spread", num_envs=num_envs, seed=seed, device=device, n_agents=n_agents, max_steps=max_steps
    )


def config(schema=MADDPGExperimentConfig, name="vmas_simple_spread", **kwargs):
    cfg = OmegaConf.structured(schema)
    cfg.env.name, cfg.env.num_envs, cfg.eval.episodes = name, 2, 2
    cfg.env.kwargs = kwargs
    return cfg


def refusal(call) -> str:
    with pytest.raises(ValueError) as refused:
        call()
    message = str(refused.value)
    assert "\n" not in message
    return message


# ---------------------------------------------------------------- the done flags the losses read
@pytest.mark.parametrize(
    "schema, reader", [(MADDPGExperimentConfig, "MADDPG's DDPGLoss"), (MASACExperimentConfig, "MASAC's SACLoss")]
)
def test_an_env_without_the_group_done_flags_is_refused_for_the_losses_that_read_them(schema, reader):
    message = refusal(lambda: make_envs(config(schema, "test_env_checks:plain_vmas")))
    assert message.startswith(
        "'test_env_checks:plain_vmas' returned an env without ('agents', 'done'), ('agents', 'terminated') "
        "in its full_done_spec (it has ['done', 'terminated']); ('next', 'agents', 'done') and "
        f"('next', 'agents', 'terminated') are read by {reader} beside the agents' reward: "
        "append GroupDoneTransform('agents', n_agents=3) (torchrl_pmic.envs)"
    )
    # the fix it gives passes; so does the same env for QMIX, whose loss reads the root's flags
    env, _ = make_envs(config(schema, "test_env_checks:plain_vmas_with_group_flags"))
    assert ("agents", "terminated") in env.full_done_spec.keys(True, True)
    env, _ = make_envs(config(QMIXExperimentConfig, "test_env_checks:plain_vmas"), continuous_actions=False)
    assert ("next", "agents", "episode_reward") in env.rollout(2).keys(True)  # its own transforms were appended


def test_group_done_flags_of_another_shape_than_the_group_reward_are_refused():
    message = refusal(lambda: make_envs(config(name="test_env_checks:plain_vmas_with_group_flags", group_n_agents=2)))
    assert message.startswith(
        "'test_env_checks:plain_vmas_with_group_flags' returned an env whose ('agents', 'done') has the shape "
        "[2, 2, 1] in its full_done_spec, not that of ('agents', 'reward'), [2, 3, 1], as MADDPG's DDPGLoss reads them"
    )


def test_the_contract_is_checked_for_a_registered_env_too(monkeypatch):
    monkeypatch.setitem(ENVS, "registered_plain_vmas", plain_vmas)
    make_env("registered_plain_vmas", num_envs=2)  # what every example reads is there
    message = refusal(lambda: make_envs(config(name="registered_plain_vmas")))
    assert message.startswith("'registered_plain_vmas' returned an env without ('agents', 'done'), ")
    monkeypatch.setitem(ENVS, "registered_dict", lambda **kwargs: {"agents": {}})
    assert refusal(lambda: make_env("registered_dict", num_envs=2)) == (
        "'registered_dict' returned a dict, expected a TorchRL env (torchrl.envs.EnvBase)"
    )


def test_an_env_without_the_root_done_flag_is_refused():
    from torchrl.envs import ExcludeTransform

    env = make_env("vmas_simple_spread", num_envs=2)
    check_env_contract("vmas_simple_spread", env)
    env.append_transform(ExcludeTransform("done", "terminated", "truncated"))
    message = refusal(lambda: check_env_contract("no_root_flags", env))
    assert message.startswith("'no_root_flags' returned an env without 'done' in its full_done_spec (it has [")
    assert "('next', 'done') is read by the examples: report the flag at the env's root" in message


# ---------------------------------------------------------------- the factory's keywords
def test_a_factory_without_a_keyword_every_factory_is_called_with_is_refused_before_it_is_called():
    message = refusal(lambda: make_env("test_env_checks:factory_without_seed", num_envs=2))
    assert message == (
        "'test_env_checks:factory_without_seed' takes no seed keyword, which every env factory is called with: "
        "define it as def factory_without_seed(*, num_envs, seed, device, **kwargs) (its signature is "
        "factory_without_seed(*, num_envs, device, n_agents=3, max_steps=25); docs/adding-an-environment.md)"
    )
    assert refusal(lambda: make_envs(config(QMIXExperimentConfig, "test_env_checks:factory_without_seed"))) == message


def test_a_factory_without_a_keyword_the_config_passes_or_needing_one_nothing_passes_is_refused():
    assert refusal(lambda: make_envs(config(name="test_env_checks:factory_without_n_agents"))).startswith(
        "'test_env_checks:factory_without_n_agents' takes no n_agents keyword, which the config passes it "
        "(env.n_agents=3): add n_agents to its keywords, or **kwargs to take those it does not use"
    )
    assert refusal(lambda: make_envs(config(name="test_env_checks:continuous_only", view_radius=1))).startswith(
        "'test_env_checks:continuous_only' takes no view_radius keyword, which the config passes it "
        "(+env.kwargs.view_radius=1)"
    )
    assert refusal(lambda: make_envs(config(name="torchrl_pmic.envs:make_vmas_env"))).startswith(
        "'torchrl_pmic.envs:make_vmas_env' needs a scenario keyword, which nothing passes it: "
        "set +env.kwargs.scenario=<value>, or give it a default (its signature is make_vmas_env(scenario, *, "
    )
    env, _ = make_envs(config(name="torchrl_pmic.envs:make_vmas_env", scenario="simple_spread"))
    assert env.batch_size == (2,)


def test_a_keyword_of_the_examples_own_is_left_to_the_call_a_type_error_as_qmix_expects():
    # qmix_pmic.py turns this TypeError into "env=... has no discrete-action variant, which QMIX needs"
    with pytest.raises(TypeError, match="continuous_actions"):
        make_envs(config(QMIXExperimentConfig, "test_env_checks:continuous_only"), continuous_actions=False)


# ---------------------------------------------------------------- the device
def test_a_cuda_device_torch_cannot_use_is_refused_before_any_factory_is_called(monkeypatch):
    called = []
    monkeypatch.setitem(ENVS, "spy", lambda **kwargs: called.append(kwargs))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.version, "cuda", None)
    message = f"device='cuda': this torch ({torch.__version__}) is built without CUDA; use device=cpu"
    assert refusal(lambda: check_device("cuda")) == message
    assert refusal(lambda: make_env("spy", device="cuda")) == message
    cfg = config(name="spy")
    cfg.device = "cuda"
    assert refusal(lambda: make_envs(cfg)) == message
    monkeypatch.setattr(torch.version, "cuda", "12.8")
    assert refusal(lambda: check_device("cuda:0")) == (
        f"device='cuda:0': torch {torch.__version__} (CUDA 12.8) sees no CUDA GPU here; use device=cpu"
    )
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert refusal(lambda: check_device("cuda:1")) == (
        "device='cuda:1': torch sees 1 CUDA device here (cuda:0); use one of them, or device=cpu"
    )
    check_device("cuda:0")
    assert called == []


def test_a_device_torch_does_not_know_is_refused():
    assert refusal(lambda: check_device("gpu")).startswith("device='gpu': not a device torch knows (")
    assert refusal(lambda: check_device("gpu")).endswith("); use device=cpu or device=cuda")
    check_device("cpu")
    check_device(torch.device("cpu"))


# ---------------------------------------------------------------- the examples, as a user runs them
def run_refused(tmp_path, example, overrides, *, pythonpath=False):
    from example_runs import ROOT, TINY, run_python

    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    if pythonpath:  # this module importable as test_env_checks, as a user's own module would be
        tests = str(Path(__file__).resolve().parent)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")]))
    return run_python(
        [ROOT / "examples" / f"{example}.py", *TINY, *overrides, "total_frames=800"], env=env, cwd=tmp_path
    )


@pytest.mark.parametrize(
    "example, overrides, message",
    [
        (
            "maddpg_pmic",
            PLAIN_VMAS,
            "error: 'torchrl.envs.libs.vmas:VmasEnv' returned an env without ('agents', 'done'), "
            "('agents', 'terminated') in its full_done_spec",
        ),
        (
            "masac_pmic",
            PLAIN_VMAS,
            "error: 'torchrl.envs.libs.vmas:VmasEnv' returned an env without ('agents', 'done'), ",
        ),
        (
            "maddpg_pmic",
            ["env.name=test_env_checks:factory_without_seed"],
            "error: 'test_env_checks:factory_without_seed' takes no seed keyword, which every env factory is called "
            "with: define it as def factory_without_seed(*, num_envs, seed, device, **kwargs)",
        ),
        ("maddpg_pmic", ["device=cuda"], "error: device='cuda': this torch ("),
        ("qmix_pmic", ["device=cuda"], "error: device='cuda': this torch ("),
        ("maddpg_pmic", ["env=env_schema"], "error: env=env_schema: no such env config (the choices: cooperative_"),
        ("masac_pmic", ["logger=logger_schema"], "error: logger=logger_schema: no such logger config (the choices: "),
    ],
)
def test_the_example_refuses_it_in_one_line_before_anything_is_written(tmp_path, example, overrides, message):
    pytest.importorskip("hydra")
    if "device=cuda" in overrides and torch.cuda.is_available():
        pytest.skip("a CUDA device is available here")
    result = run_refused(tmp_path, example, overrides, pythonpath=any("test_env_checks" in o for o in overrides))
    assert result.returncode == 1, result.stderr[-3000:]
    assert result.stderr.strip().startswith(message), result.stderr[-3000:]
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr[-3000:]
    assert sorted(path.name for path in tmp_path.iterdir()) == []  # no outputs/<date>/<time>/ left behind


@pytest.mark.parametrize("example", ["maddpg_pmic", "qmix_pmic", "masac_pmic"])
def test_help_offers_no_schema_as_a_choice(tmp_path, example):
    pytest.importorskip("hydra")
    from example_runs import ROOT, run_python

    result = run_python(
        [ROOT / "examples" / f"{example}.py", "--help"], env={**os.environ, "OMP_NUM_THREADS": "1"}, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr[-3000:]
    groups = result.stdout.split("== Configuration groups ==")[1].split("== Config ==")[0]
    env_line = next(line for line in groups.splitlines() if line.startswith("env: "))
    assert env_line.startswith("env: cooperative_navigation, halfcheetah_2x3,") and "schema" not in env_line
    assert "logger: csv, none, tensorboard, wandb\n" in groups
    assert "_schema" not in result.stdout


@pytest.mark.parametrize("example", ["maddpg_pmic", "qmix_pmic", "masac_pmic"])
def test_the_flags_checked_are_those_the_example_s_loss_reads(example):
    from example_runs import example_module

    from torchrl_pmic.envs import CONTRACT, GROUP_DONE_FLAGS
    from torchrl_pmic.experiments.environments import LOSS_READS, loss_reads

    schema, make = {
        "maddpg_pmic": (MADDPGExperimentConfig, "make_maddpg"),
        "qmix_pmic": (QMIXExperimentConfig, "make_qmix"),
        "masac_pmic": (MASACExperimentConfig, "make_masac"),
    }[example]
    cfg = config(schema)
    env, _ = make_envs(cfg, **({"continuous_actions": False} if example == "qmix_pmic" else {}))
    parts = getattr(example_module(example), make)(env, cfg)
    loss = next(part for part in parts if isinstance(part, LossModule))
    _, reads = loss_reads(cfg)
    checked = {key for _, key in (*CONTRACT, *reads)}
    assert {loss.tensor_keys.done, loss.tensor_keys.terminated} <= checked
    assert LOSS_READS["MADDPGExperimentConfig"][1] == LOSS_READS["MASACExperimentConfig"][1] == GROUP_DONE_FLAGS
