"""The runner's tools (torchrl_pmic.experiments): checkpoints, RNG capture, the curve, the noise schedule."""

import random
import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_pmic.experiments import checkpoint, exploration, logging, rng


def filled_buffer(n=37, capacity=10_000):
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=8)
    checkpoint.compact_storage_checkpoints(rb)
    rb.extend(TensorDict({"obs": torch.randn(n, 3), "next": {"r": torch.randn(n, 1)}}, [n]))
    return rb


def test_checkpoint_round_trip_holds_only_the_filled_part(tmp_path):
    rb = filled_buffer()
    state = {"frames": 37, "weights": torch.arange(4.0), "nested": {"a": [1, 2.5]}}
    path = checkpoint.save_checkpoint(tmp_path / "ckpt", 37, state, rb)
    size = sum(f.stat().st_size for f in (path / "replay").rglob("*") if f.is_file())
    assert size < 100_000  # the capacity (10 000 rows) is not written
    fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(10_000), batch_size=8)
    checkpoint.compact_storage_checkpoints(fresh)
    loaded = checkpoint.load_checkpoint(tmp_path / "ckpt", fresh)
    assert loaded["frames"] == 37 and torch.equal(loaded["weights"], state["weights"])
    assert len(fresh) == 37
    assert (fresh.storage[:37] == rb.storage[:37]).all()
    fresh.extend(TensorDict({"obs": torch.zeros(2, 3), "next": {"r": torch.zeros(2, 1)}}, [2]))
    assert len(fresh) == 39


LOAD_PEAK = """
import resource, sys
import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl_pmic.experiments.checkpoint import compact_storage_checkpoints
fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(int(sys.argv[2])))
compact_storage_checkpoints(fresh)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
fresh.loads(sys.argv[1])
assert len(fresh) == 1000 and fresh.storage._storage.shape[0] == int(sys.argv[2])
print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024)
"""


def test_a_resumed_run_holds_the_replay_capacity_once_while_it_loads(tmp_path):
    capacity, width = 2_000_000, 32  # 256 MB of float32
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity))
    checkpoint.compact_storage_checkpoints(rb)
    rb.extend(TensorDict({"obs": torch.randn(1000, width)}, [1000]))
    rb.dumps(tmp_path / "replay")
    del rb
    script = tmp_path / "load.py"
    script.write_text(LOAD_PEAK)
    out = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "replay"), str(capacity)],
        capture_output=True,
        text=True,
        check=True,
    )
    peak_growth = int(out.stdout.split()[-1])
    # padding a full-capacity copy beside the storage grew it by twice the capacity (512 MB)
    assert peak_growth < capacity * width * 4 / 2, f"the load grew the peak by {peak_growth / 2**20:.0f} MiB"


def test_checkpoints_are_kept_and_latest_points_at_the_newest(tmp_path):
    rb = filled_buffer()
    for frames in (10, 20, 30):
        checkpoint.save_checkpoint(tmp_path, frames, {"frames": frames}, rb, keep=2)
    kept = sorted(p.name for p in tmp_path.glob("frames_*"))
    assert kept == ["frames_000000000020", "frames_000000000030"]
    assert checkpoint.latest_checkpoint(tmp_path).name == "frames_000000000030"
    assert not list(tmp_path.glob(".tmp-*"))


def test_corrupt_checkpoint_names_the_file(tmp_path):
    rb = filled_buffer()
    path = checkpoint.save_checkpoint(tmp_path, 1, {"frames": 1}, rb)
    (path / "state.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(RuntimeError, match="state.pt"):
        checkpoint.load_checkpoint(path, filled_buffer())
    with pytest.raises(FileNotFoundError, match="no such folder"):
        checkpoint.latest_checkpoint(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no checkpoint"):
        checkpoint.latest_checkpoint(tmp_path / "empty")


def test_run_folder_is_the_run_a_resume_path_names(tmp_path):
    rb = filled_buffer()
    path = checkpoint.save_checkpoint(tmp_path / "run" / "checkpoints", 5, {"frames": 5}, rb)
    for given in (tmp_path / "run", tmp_path / "run" / "checkpoints", path):
        assert checkpoint.run_folder(given) == tmp_path / "run"
    elsewhere = tmp_path / "state"  # a checkpoint folder in no run (a compact state exported elsewhere)
    path.rename(elsewhere)
    assert checkpoint.run_folder(elsewhere) is None and checkpoint.run_folder(tmp_path / "nowhere") is None


def test_rng_capture_restores_every_stream():
    state = rng.capture_rng()
    first = (torch.rand(3), random.random())
    rng.restore_rng(state)
    assert torch.equal(torch.rand(3), first[0]) and random.random() == first[1]
    # what an isolated block draws does not move the streams
    rng.restore_rng(state)
    with rng.isolated_rng():
        torch.rand(100), random.random()
    assert torch.equal(torch.rand(3), first[0]) and random.random() == first[1]


def test_learning_curve_png(tmp_path):
    pytest.importorskip("matplotlib")
    logging.plot_learning_curve([0, 10, 20], [-3.0, -2.0, -1.5], tmp_path / "c.png", title="t", baseline=-3.5)
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


def test_anneal_noise_matches_torchrl_step():
    from torchrl.data import Bounded
    from torchrl.modules import AdditiveGaussianModule

    spec = Bounded(-1.0, 1.0, shape=(2,))
    ours, theirs = (
        AdditiveGaussianModule(spec, sigma_init=1.0, sigma_end=0.1, annealing_num_steps=1000) for _ in range(2)
    )
    done = 0
    for frames in (300, 300, 600):  # the last call hits the floor
        exploration.anneal_noise(ours, frames)
        theirs.step(frames)
        done += frames
        assert float(ours.sigma) == pytest.approx(max(0.1, 1.0 - done * 0.9 / 1000), abs=1e-6)
        # TorchRL's per-frame float32 subtractions drift a little from the exact schedule
        torch.testing.assert_close(ours.sigma, theirs.sigma, atol=1e-4, rtol=0)


class _Payload:
    """Unpickling this runs code: what a tampered checkpoint could hold."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_tampered_pickle_in_a_checkpoint_is_refused_before_it_runs(tmp_path):
    import pickle

    rb = filled_buffer()
    path = checkpoint.save_checkpoint(tmp_path, 1, {"frames": 1}, rb)
    marker = tmp_path / "payload-ran"
    (path / "replay" / "prefetch.pkl").write_bytes(pickle.dumps(_Payload(str(marker))))
    with pytest.raises(RuntimeError, match="prefetch.pkl"):
        checkpoint.load_checkpoint(path, filled_buffer())
    assert not marker.exists()


def test_pmic_weights_option_reaches_the_transform_and_the_checkpoint(tmp_path):
    pytest.importorskip("vmas")
    from example_runs import example_module as example
    from omegaconf import OmegaConf

    from torchrl_pmic.envs import make_env
    from torchrl_pmic.experiments.config import MADDPGExperimentConfig, check_config

    make_replay_and_pmic = example("maddpg_pmic").make_replay_and_pmic
    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.pmic.weights, cfg.pmic.warmup_transitions, cfg.train.batch_size = "reward_scale", 0, 64
    cfg.pmic.estimate_floor, cfg.pmic.positive_ties = 0.25, "replace_oldest"
    cfg.train.replay_size, cfg.pmic.positive_capacity = 10_000, 50  # D+ full: the rest goes to D-
    check_config(cfg)
    env = make_env("vmas_simple_spread", num_envs=16)
    replay, pmic = make_replay_and_pmic(env, cfg)
    assert (pmic.transform.weights, pmic.transform.estimate_floor, replay.positive_ties) == (
        "reward_scale",
        0.25,
        "replace_oldest",
    )
    replay.extend(env.rollout(25, break_when_any_done=False).reshape(-1))
    batch = replay.sample()
    assert int(pmic.transform.mine_scale.updates) == 1 and float(pmic.transform.club_scale.m2) > 0
    assert float(pmic.bonus_record(batch)["pmic_reward_scale"]) == float(pmic.transform.reward_scale.value) > 0
    # the running scales are saved with the replay the transform sits on
    path = checkpoint.save_checkpoint(tmp_path, 100, {"frames": 100}, replay)
    fresh_replay, fresh = make_replay_and_pmic(env, cfg)
    checkpoint.load_checkpoint(path, fresh_replay)
    assert float(fresh.transform.club_scale.value) == float(pmic.transform.club_scale.value)
    assert float(fresh.transform.reward_scale.value) == float(pmic.transform.reward_scale.value)
    for option, value, message in (
        ("weights", "bits", "pmic.weights must be nats, reward_units or reward_scale, got 'bits'"),
        ("positive_ties", "newest", "pmic.positive_ties must be keep_oldest or replace_oldest, got 'newest'"),
        ("estimate_floor", 0.0, r"pmic.estimate_floor must be > 0 \(nats\), got 0.0"),
        ("warmup_report_frames", -1, "pmic.warmup_report_frames must be >= 0, got -1"),
    ):
        bad = cfg.copy()
        bad.pmic[option] = value
        with pytest.raises(ValueError, match=message):
            check_config(bad)
    cfg.pmic.scale_momentum = 1.0
    with pytest.raises(ValueError, match=r"pmic.scale_momentum must be in \[0, 1\), got 1.0"):
        check_config(cfg)


@pytest.mark.parametrize("implementation", ["fused", "fused_softplus", "tensor"])
def test_mine_options_reach_the_estimator_and_a_wrong_way_is_refused(implementation):
    pytest.importorskip("vmas")
    from example_runs import example_module as example
    from omegaconf import OmegaConf

    from torchrl_pmic.envs import make_env
    from torchrl_pmic.experiments.config import MADDPGExperimentConfig, check_config

    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.pmic.mine.implementation = implementation
    check_config(cfg)
    _, pmic = example("maddpg_pmic").make_replay_and_pmic(make_env("vmas_simple_spread", num_envs=2), cfg)
    assert pmic.transform.mine.implementation == implementation
    cfg.pmic.mine.implementation = "log1p"
    with pytest.raises(
        ValueError, match="pmic.mine.implementation must be fused, fused_softplus or tensor, got 'log1p'"
    ):
        check_config(cfg)


@pytest.mark.parametrize("discrete", [False, True])  # CLUB, or QMIX's CategoricalCLUB
def test_pmic_estimators_and_their_optimiser_are_on_the_configured_device(monkeypatch, discrete):
    # only a CPU here: the test checks that the parts are moved to cfg.device, and where they end up
    pytest.importorskip("vmas")
    from example_runs import example_module as example
    from omegaconf import OmegaConf

    from torchrl_pmic.envs import make_env
    from torchrl_pmic.experiments.config import MADDPGExperimentConfig, QMIXExperimentConfig

    builders = example("qmix_pmic" if discrete else "maddpg_pmic")  # QMIX's: on the env's discrete actions
    moved = []
    to = torch.nn.Module.to

    def spy(module, *args, **kwargs):
        moved.append((type(module).__name__, args))
        return to(module, *args, **kwargs)

    monkeypatch.setattr(torch.nn.Module, "to", spy)
    cfg = OmegaConf.structured(QMIXExperimentConfig if discrete else MADDPGExperimentConfig)
    cfg.device, cfg.pmic.weights = "cpu", "reward_scale"  # the transform's running scales too
    env = make_env("vmas_simple_spread", num_envs=2, continuous_actions=not discrete)
    _, pmic = builders.make_replay_and_pmic(env, cfg)
    assert {("PMICRewardTransform", ("cpu",)), ("DualMILoss", ("cpu",))} <= set(moved)
    estimators = (pmic.transform.mine, pmic.transform.club)
    assert estimators == (pmic.mi_loss.mine_loss.mine, pmic.mi_loss.club_loss.club)  # moved with both
    tensors = [*pmic.transform.parameters(), *pmic.transform.buffers(), *pmic.mi_loss.buffers()]
    assert tensors and {tensor.device for tensor in tensors} == {torch.device(cfg.device)}
    optimised = [param for group in pmic.optimizer.param_groups for param in group["params"]]
    assert {id(param) for param in optimised} == {id(param) for param in pmic.mi_loss.parameters()}


def test_check_config_needs_an_example_config_and_a_run_is_read_on_its_examples_schema(tmp_path):
    from omegaconf import OmegaConf

    from torchrl_pmic.experiments.config import (
        MADDPGExperimentConfig,
        QMIXExperimentConfig,
        check_config,
        load_run_config,
    )

    with pytest.raises(TypeError, match="check_config needs a structured config of an example's config class"):
        check_config(OmegaConf.create({"pmic": {"window": -5}}))
    # a QMIX run's options as Hydra writes them: read on QMIX's schema, not MADDPG's
    saved = OmegaConf.to_container(OmegaConf.structured(QMIXExperimentConfig))
    saved["qmix"]["mixer"], saved["pmic"]["warmup_transitions"] = "vdn", 700
    (tmp_path / ".hydra").mkdir()
    OmegaConf.save(OmegaConf.create(saved), tmp_path / ".hydra" / "config.yaml")
    cfg = load_run_config(tmp_path, QMIXExperimentConfig)
    assert OmegaConf.get_type(cfg) is QMIXExperimentConfig and OmegaConf.to_container(cfg) == saved
    check_config(cfg)
    with pytest.raises(ValueError, match=r"config\.yaml: qmix is not an option of MADDPGExperimentConfig \(a run of"):
        load_run_config(tmp_path)
    # the package reads today's spelling only: a run made with former option names is the reproduction side's
    # to read (benchmarks/reproduction/run_configs.py)
    saved = OmegaConf.to_container(OmegaConf.structured(MADDPGExperimentConfig))
    saved["pmic"]["warmup"] = saved["pmic"].pop("warmup_transitions")
    OmegaConf.save(OmegaConf.create(saved), tmp_path / ".hydra" / "config.yaml")
    with pytest.raises(ValueError, match=r"config\.yaml: pmic\.warmup is not an option of MADDPGExperimentConfig"):
        load_run_config(tmp_path)
    saved["pmic"]["warmup_transitions"] = saved["pmic"].pop("warmup")
    saved["pmic"]["alpha"] = "abc"
    OmegaConf.save(OmegaConf.create(saved), tmp_path / ".hydra" / "config.yaml")
    with pytest.raises(ValueError, match=r"config\.yaml: pmic\.alpha: Value 'abc' of type 'str' could not be"):
        load_run_config(tmp_path)


def test_a_run_config_that_is_not_a_mapping_is_refused_with_its_path(tmp_path):
    from torchrl_pmic.experiments.config import load_run_config

    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text("- seed\n- 3\n")
    with pytest.raises(ValueError, match=r"config\.yaml: expected a mapping of options, got a ListConfig"):
        load_run_config(tmp_path)


def test_a_resume_may_change_when_the_inactive_warm_up_is_reported_but_not_the_warm_up():
    from omegaconf import OmegaConf

    from torchrl_pmic.experiments.config import MADDPGExperimentConfig, resume_options

    saved = OmegaConf.to_container(OmegaConf.structured(MADDPGExperimentConfig))
    cfg = OmegaConf.structured(MADDPGExperimentConfig)
    cfg.pmic.warmup_report_frames = 50_000
    given = {"pmic.warmup_report_frames"}
    resumed, changed = resume_options(saved, cfg, where="resume='run'", frames=3200, given=given)
    assert resumed.pmic.warmup_report_frames == 50_000
    assert changed == {"pmic.warmup_report_frames": [100_000, 50_000]}
    cfg.pmic.warmup_transitions = 100
    with pytest.raises(ValueError, match="pmic.warmup_transitions=100 would change what the run computes"):
        resume_options(saved, cfg, where="resume='run'", frames=3200, given={"pmic.warmup_transitions"})


def test_a_ctrl_c_outside_training_says_what_was_written(tmp_path, monkeypatch, capsys):
    from torchrl_pmic.experiments import output
    from torchrl_pmic.experiments.config import hydra_errors_as_one_line

    def interrupted() -> tuple[int, str]:
        with pytest.raises(SystemExit) as stop, hydra_errors_as_one_line():
            raise KeyboardInterrupt
        return stop.value.code, capsys.readouterr().err.strip()

    monkeypatch.setattr(output, "FINISHED_RUN_DIRS", [])
    assert interrupted() == (130, "stopped by Ctrl-C before training began: nothing was written to continue from")
    output.FINISHED_RUN_DIRS.append(tmp_path / "a")
    assert interrupted() == (
        130,
        f"stopped by Ctrl-C after the run in {tmp_path / 'a'} had finished, its curve and summary written; "
        "no training was under way",
    )
    output.FINISHED_RUN_DIRS.append(tmp_path / "b")
    assert interrupted() == (
        130,
        f"stopped by Ctrl-C after 2 runs had finished (the last in {tmp_path / 'b'}), each with its curve and "
        "summary written; no training was under way",
    )
