"""examples/qmix_pmic.py and examples/masac_pmic.py as a user runs them, and their parts in process."""

import math
import re
import shutil
from pathlib import Path

import pytest
import torch
from example_runs import ROOT, run_example, summary
from example_runs import example_module as example
from omegaconf import OmegaConf

pytest.importorskip("hydra")
pytest.importorskip("vmas")

from torchrl.collectors import Collector  # noqa: E402

from torchrl_pmic.experiments.config import MASACExperimentConfig, QMIXExperimentConfig  # noqa: E402
from torchrl_pmic.experiments.environments import make_envs  # noqa: E402
from torchrl_pmic.experiments.qmix import with_team_reward  # noqa: E402


def run(tmp_path, example, *overrides, name="run", check=True, tiny=True):
    return run_example(tmp_path, example, *overrides, name=name, check=check, tiny=tiny)


def last_values(run_dir: Path, example: str, names) -> dict:
    root = run_dir / "logs" / example / "scalars"
    return {name: float((root / f"{name}.csv").read_text().splitlines()[-1].split(",")[1]) for name in names}


# ---------------------------------------------------------------- QMIX
@pytest.mark.parametrize(
    "env_option, extra",
    [
        ("vmas_simple_spread", []),
        (
            "wildlife_rescue",
            [
                "env.num_envs=4",
                "collector.frames_per_batch=480",
                "train.frames_per_update=80",
                "eval.interval_frames=960",
            ],
        ),
        ("predator_prey", []),
        (
            "mpe2_simple_spread",
            [
                "env.num_envs=2",
                "collector.frames_per_batch=100",
                "train.frames_per_update=50",
                "eval.interval_frames=400",
            ],
        ),
    ],
)
def test_qmix_runs_on_every_discrete_env_with_finite_losses(tmp_path, env_option, extra):
    if env_option.startswith("mpe2"):
        pytest.importorskip("mpe2")
    result, run_dir = run(
        tmp_path,
        "qmix_pmic",
        f"env={env_option}",
        *extra,
        "total_frames=960" if env_option == "wildlife_rescue" else "total_frames=800",
    )
    info = summary(result)
    assert info["pmic"] == "True" and info["mixer"] == "qmix"
    values = last_values(
        run_dir,
        "qmix_pmic",
        ["train/loss", "train/loss_mine", "train/loss_club", "train/mi_club", "train/pmic_bonus", "train/epsilon"],
    )
    assert all(math.isfinite(v) for v in values.values()), values
    assert 0.05 <= values["train/epsilon"] < 1.0  # annealed from 1


def test_plain_qmix_and_vdn(tmp_path):
    result, run_dir = run(tmp_path, "qmix_pmic", "pmic.enabled=false", "qmix.mixer=vdn", "total_frames=800")
    info = summary(result)
    assert info["pmic"] == "False" and info["mixer"] == "vdn"
    assert not (run_dir / "logs/qmix_pmic/scalars/pmic").exists()


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["env=smacv2", "env.map=3s5z"], "error: env=smacv2 needs StarCraft II and smacv2: "),
        (["env=halfcheetah_6x1"], "error: env=halfcheetah_6x1 has no discrete-action variant, which QMIX needs"),
        (["qmix.mixer=qtran"], "error: qmix.mixer must be qmix or vdn, got 'qtran'"),
        (["qmix.eps_end=0.5", "qmix.eps_init=0.2"], "error: need 0 <= qmix.eps_end <= qmix.eps_init <= 1"),
    ],
)
def test_qmix_refusals_name_what_is_missing(tmp_path, overrides, message):
    result, _ = run(tmp_path, "qmix_pmic", *overrides, check=False, tiny=False)
    assert result.returncode != 0
    assert message in result.stderr
    assert len([line for line in result.stderr.splitlines() if line.startswith("error:")]) == 1


@pytest.mark.parametrize(
    "config_name, override, refused",
    [
        ("maddpg_pmic", "exploration.sigma_init=0.3", False),
        ("maddpg_pmic", "train.actor_lr=0.01", False),
        ("qmix_pmic", "exploration.sigma_init=0.3", True),
        ("qmix_pmic", "+exploration.sigma_end=0.1", True),
        ("qmix_pmic", "model.share_actor_params=true", True),
        ("qmix_pmic", "train.critic_lr=0.01", True),
        ("qmix_pmic", "train.gamma=0.9", False),
        ("qmix_pmic", "env=wildlife_rescue", False),  # its actor lr lives in conf/actor_critic/, which QMIX skips
        ("masac_pmic", "exploration.annealing_frames=10", True),
        ("masac_pmic", "train.target_actor=false", True),
        ("masac_pmic", "train.actor_lr=0.01", False),
    ],
)
def test_options_an_example_does_not_have_are_refused(config_name, override, refused):
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException

    from torchrl_pmic.experiments.config import check_config, register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        if not refused:
            check_config(compose(config_name, overrides=[override]))
            return
        key = override.split("=")[0].lstrip("+")
        if override.startswith("+"):  # Hydra adds the key; the example's check refuses it
            with pytest.raises(ValueError, match=f"^{re.escape(key.split('.')[0])}: this example has no such option"):
                check_config(compose(config_name, overrides=[override]))
            return
        with pytest.raises(ConfigCompositionException, match=re.escape(key)):
            compose(config_name, overrides=[override])


def test_actor_critic_settings_follow_the_env():
    from hydra import compose, initialize_config_dir

    from torchrl_pmic.experiments.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        assert compose("maddpg_pmic", overrides=["env=wildlife_rescue"]).train.actor_lr == 0.001
        assert compose("masac_pmic", overrides=["env=wildlife_rescue"]).train.actor_lr == 0.001
        assert compose("maddpg_pmic", overrides=["env=predator_prey"]).train.actor_lr == 0.0001
        assert "actor_lr" not in compose("qmix_pmic", overrides=["env=wildlife_rescue"]).train


def test_smac_weights_follow_the_map():
    from hydra import compose, initialize_config_dir

    from torchrl_pmic.experiments.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for map_name, (alpha, beta) in (
            ("MMM2", (0.0001, 0.0001)),
            ("2s3z", (0.001, 0.1)),
            ("10m_vs_11m", (0.01, 0.01)),
        ):
            cfg = compose("qmix_pmic", overrides=["env=smacv2", f"env.map={map_name}"])
            assert (cfg.pmic.alpha, cfg.pmic.beta) == (alpha, beta)
            assert (cfg.pmic.positive_capacity, cfg.pmic.negative_capacity, cfg.pmic.batch_size) == (500, 3000, 128)


def _tiny_cfg(schema):
    cfg = OmegaConf.structured(schema)
    cfg.env.num_envs, cfg.collector.frames_per_batch = 4, 200
    cfg.train.batch_size, cfg.pmic.batch_size, cfg.pmic.warmup_transitions = 64, 64, 0
    cfg.pmic.positive_capacity = cfg.pmic.negative_capacity = 100
    cfg.train.replay_size, cfg.eval.episodes = 2000, 2
    return cfg


def _changed(module, before: dict) -> bool:
    return all(not torch.equal(p, before[name]) for name, p in module.named_parameters() if p.requires_grad)


def test_qmix_parts_train_the_q_network_and_both_estimators():
    torch.manual_seed(0)
    cfg = _tiny_cfg(QMIXExperimentConfig)
    env, _ = make_envs(cfg, continuous_actions=False)
    qmix_example = example("qmix_pmic")
    _, policy_explore, loss, target_updater, optim = qmix_example.make_qmix(env, cfg)
    replay, pmic = qmix_example.make_replay_and_pmic(env, cfg)
    mi_loss = pmic.mi_loss
    assert type(mi_loss.club_loss.club).__name__ == "CategoricalCLUB"
    collector = Collector(
        env, policy_explore, frames_per_batch=400, total_frames=-1, auto_register_policy_transforms=False
    )
    data = with_team_reward(next(iter(collector)))
    collector.shutdown()
    one_hot = data["agents", "action_one_hot"]
    assert torch.equal(one_hot.argmax(-1), data["agents", "action"]) and one_hot.sum(-1).eq(1).all()
    torch.testing.assert_close(data["next", "reward"], data["next", "agents", "reward"].mean(-2))
    replay.extend(data.reshape(-1))
    assert len(replay.positive) > 0 and len(replay.negative) > 0
    before_q = {n: p.detach().clone() for n, p in loss.named_parameters()}
    before_mi = {n: p.detach().clone() for n, p in mi_loss.named_parameters()}
    for _ in range(3):
        out = pmic.estimator_step()
        assert all(torch.isfinite(v).all() for v in out.values()) and {"loss_mine", "loss_club"} <= set(out)
        batch = replay.sample()
        assert "pmic_reward" in batch["next"].keys()
        losses = loss(batch)  # the example's update
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), cfg.train.max_grad_norm)
        optim.step()
        optim.zero_grad()
        target_updater.step()
        assert torch.isfinite(losses["loss"])
    assert _changed(mi_loss, before_mi)
    q_params = {n: p for n, p in loss.named_parameters() if "target" not in n}
    assert any(not torch.equal(p, before_q[n]) for n, p in q_params.items())


# ---------------------------------------------------------------- MASAC
@pytest.mark.parametrize(
    "env_option, extra",
    [
        ("vmas_simple_spread", []),
        (
            "wildlife_rescue",
            [
                "env.num_envs=4",
                "collector.frames_per_batch=480",
                "train.frames_per_update=80",
                "eval.interval_frames=960",
                "masac.num_qvalue_nets=1",
            ],
        ),
    ],
)
def test_masac_runs_with_finite_losses(tmp_path, env_option, extra):
    total = "total_frames=960" if env_option == "wildlife_rescue" else "total_frames=800"
    result, run_dir = run(tmp_path, "masac_pmic", f"env={env_option}", *extra, total)
    info = summary(result)
    assert info["pmic"] == "True"
    assert info["num_qvalue_nets"] == ("1" if env_option == "wildlife_rescue" else "2")
    values = last_values(
        run_dir,
        "masac_pmic",
        [
            "train/loss_actor",
            "train/loss_qvalue",
            "train/loss_alpha",
            "train/alpha",
            "train/loss_mine",
            "train/loss_club",
        ],
    )
    assert all(math.isfinite(v) for v in values.values()), values


def test_plain_masac(tmp_path):
    result, run_dir = run(tmp_path, "masac_pmic", "pmic.enabled=false", "total_frames=800")
    assert summary(result)["pmic"] == "False"
    assert not (run_dir / "logs/masac_pmic/scalars/pmic").exists()


def test_masac_parts_train_actor_critic_and_estimators():
    torch.manual_seed(0)
    cfg = _tiny_cfg(MASACExperimentConfig)
    cfg.masac.num_qvalue_nets = 1
    env, _ = make_envs(cfg)
    masac_example = example("masac_pmic")
    policy, loss, target_updater, actor_optim, critic_optim, alpha_optim = masac_example.make_masac(env, cfg)
    assert loss.num_qvalue_nets == 1
    replay, pmic = masac_example.make_replay_and_pmic(env, cfg)
    mi_loss = pmic.mi_loss
    collector = Collector(env, policy, frames_per_batch=400, total_frames=-1, auto_register_policy_transforms=False)
    replay.extend(next(iter(collector)).reshape(-1))
    collector.shutdown()
    before = {n: p.detach().clone() for n, p in loss.named_parameters()}
    before_mi = {n: p.detach().clone() for n, p in mi_loss.named_parameters()}
    for _ in range(3):
        pmic.estimator_step()
        losses = loss(replay.sample())  # the example's update
        (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
        for optim in (critic_optim, actor_optim):
            torch.nn.utils.clip_grad_norm_(optim.param_groups[0]["params"], cfg.train.max_grad_norm)
            optim.step()
            optim.zero_grad()
        alpha_optim.step()
        alpha_optim.zero_grad()
        target_updater.step()
        assert torch.isfinite(losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"])
    assert _changed(mi_loss, before_mi)
    for part in ("actor_network_params", "qvalue_network_params"):
        assert any(not torch.equal(p, before[n]) for n, p in loss.named_parameters() if n.startswith(part))


def assert_same_state(a_dir: Path, b_dir: Path, frames: int) -> None:
    """The two runs' checkpoints at ``frames`` hold the same tensors, bit for bit, and the same curve."""
    name = f"checkpoints/frames_{frames:012d}/state.pt"
    a, b = (torch.load(run_dir / name, weights_only=True) for run_dir in (a_dir, b_dir))
    parts = [key for key, value in a.items() if isinstance(value, dict) and key != "logger"]
    assert {"loss", "policy", "mi_loss", "mi_optim"} <= set(parts)
    for part in parts:
        assert a[part].keys() == b[part].keys()
        for key, value in a[part].items():
            if isinstance(value, torch.Tensor):
                torch.testing.assert_close(value, b[part][key], rtol=0, atol=0, equal_nan=True)
    assert a["eval_history"] == b["eval_history"]


@pytest.mark.parametrize("example", ["qmix_pmic", "masac_pmic"])
def test_resume_continues_exactly(tmp_path, example):
    _, straight = run(
        tmp_path, example, "total_frames=1600", "checkpoint.interval_frames=800", "checkpoint.keep=2", name="straight"
    )
    # killed after its checkpoint at 800 frames: the straight run's copy, cut back to it, resumed to 1600
    cut = tmp_path / "cut"
    shutil.copytree(straight, cut)
    shutil.rmtree(cut / "checkpoints/frames_000000001600")
    (cut / "checkpoints/latest").write_text("frames_000000000800")
    run(tmp_path, example, "total_frames=1600", f"resume={cut}", name="ignored")
    assert_same_state(straight, cut, 1600)
    # ended at its total_frames (final evaluation, summary), then given more frames
    _, ended = run(tmp_path, example, "total_frames=800", name="ended")
    resumed, _ = run(tmp_path, example, "total_frames=1600", f"resume={ended}", name="ignored")
    assert summary(resumed)["frames"] == "1600" and summary(resumed)["run_dir"] == str(ended)
    assert_same_state(straight, ended, 1600)
