"""examples/maddpg_pmic.py as a user runs it: tiny overrides, a few seconds per run."""

from pathlib import Path

import pytest
import torch
from example_runs import run_example, summary

pytest.importorskip("hydra")
pytest.importorskip("vmas")

# the scalars a run logs (TorchRL's CSVLogger: one <name>.csv of "step,value" rows each)
ALWAYS = ["eval/random_return", "eval/return", "train/return", "train/loss_actor", "train/loss_value", "perf/fps"]
WITH_PMIC = [
    "train/mi_mine",
    "train/mi_club",
    "train/loss_mine",
    "train/loss_club",
    "train/pmic_bonus",
    "train/club_log_var",
    "train/pmic_bonus_per_episode",
    "train/pmic_bonus_mine",
    "train/pmic_bonus_club",
    "train/pmic_bonus_mine_per_episode",
    "train/pmic_bonus_club_per_episode",
    "pmic/threshold",
    "pmic/positive_min_return",
    "pmic/positive_size",
    "pmic/negative_size",
]


def run(tmp_path, *overrides, name="run", check=True):
    return run_example(tmp_path, "maddpg_pmic", *overrides, name=name, check=check)


def scalars(run_dir: Path) -> set:
    root = run_dir / "logs" / "maddpg_pmic" / "scalars"
    return {str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.csv")}


def test_default_env_with_pmic_writes_logs_curve_and_summary(tmp_path):
    result, run_dir = run(tmp_path, "total_frames=1600")
    info = summary(result)
    assert info["frames"] == "1600" and info["pmic"] == "True"
    assert float(info["final_eval_return"]) == pytest.approx(float(info["final_eval_return"]))
    assert set(ALWAYS + WITH_PMIC) <= scalars(run_dir)
    rows = (run_dir / "logs/maddpg_pmic/scalars/eval/return.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in rows] == ["0", "800", "1600"]
    assert (run_dir / "learning_curve.png").stat().st_size > 1000
    assert (run_dir / "summary.json").exists()
    assert (run_dir / "checkpoints" / "latest").exists()


def csv_rows(run_dir: Path, name: str) -> dict[int, float]:
    rows = (run_dir / "logs/maddpg_pmic/scalars" / f"{name}.csv").read_text().splitlines()
    return {int(step): float(value) for step, value in (row.split(",") for row in rows)}


def png_width(path: Path) -> int:
    return int.from_bytes(path.read_bytes()[16:20], "big")


def test_summary_sets_the_bonus_per_episode_beside_the_training_return(tmp_path):
    # 5 batches of 400 frames: the last fifth of training is the batch ending at frame 2000
    result, run_dir = run(tmp_path, "total_frames=2000", "pmic.beta=100000")
    info = summary(result)
    bonus, per_step = csv_rows(run_dir, "train/pmic_bonus_per_episode"), csv_rows(run_dir, "train/pmic_bonus")
    assert bonus[2000] == pytest.approx(25 * per_step[2000])  # env.max_steps = 25
    # the bonus' two terms, logged apart, sum to it; with beta = 1e5 CLUB's is nearly all of it
    mine, club = (
        csv_rows(run_dir, "train/pmic_bonus_mine_per_episode"),
        csv_rows(run_dir, "train/pmic_bonus_club_per_episode"),
    )
    assert mine[2000] + club[2000] == pytest.approx(bonus[2000], rel=1e-5, abs=1e-6)
    assert club[2000] < 0 and abs(club[2000]) > 10 * abs(mine[2000])
    assert float(info["pmic_bonus_per_episode_last_fifth"]) == pytest.approx(bonus[2000], abs=1e-4)
    train_return = csv_rows(run_dir, "train/return")[2000]
    assert float(info["train_return_per_episode_last_fifth"]) == pytest.approx(train_return, abs=1e-4)
    # beta = 1e5 makes CLUB's term dwarf the task: one line says so and names the weights
    assert abs(bonus[2000]) > abs(train_return)
    notes = [line for line in result.stdout.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and "pmic.alpha" in notes[0] and "pmic.beta" in notes[0]
    assert png_width(run_dir / "learning_curve.png") == 2 * 720  # evaluation, then the reward's two parts


def test_exploration_noise_options(tmp_path):
    result, run_dir = run(tmp_path, "total_frames=800", "exploration.noise=gaussian", name="gaussian")
    assert summary(result)["frames"] == "800"
    result, _ = run(tmp_path, "total_frames=800", "exploration.noise=uniform", name="bad", check=False)
    assert result.returncode != 0 and "exploration.noise must be ou or gaussian, got 'uniform'" in result.stderr


def test_plain_maddpg_baseline(tmp_path):
    result, run_dir = run(tmp_path, "total_frames=800", "pmic.enabled=false")
    info = summary(result)
    assert info["pmic"] == "False" and "pmic_bonus_per_episode_last_fifth" not in info
    assert float(info["train_return_per_episode_last_fifth"]) == pytest.approx(
        csv_rows(run_dir, "train/return")[800], abs=1e-4
    )
    assert "note: " not in result.stdout and png_width(run_dir / "learning_curve.png") == 720
    assert set(ALWAYS) <= scalars(run_dir)
    assert not any(name.startswith("pmic/") or "mine" in name for name in scalars(run_dir))


def test_pettingzoo_mpe2_env(tmp_path):
    pytest.importorskip("mpe2")
    result, run_dir = run(
        tmp_path,
        "env=mpe2_simple_spread",
        "env.num_envs=2",
        "collector.frames_per_batch=100",
        "total_frames=400",
        "eval.interval_frames=400",
        "train.frames_per_update=50",
    )
    assert summary(result)["env"] == "mpe2_simple_spread"
    assert {"train/mi_mine", "train/mi_club"} <= scalars(run_dir)


@pytest.mark.parametrize(
    "env_option, name", [("cooperative_navigation", "cooperative_navigation"), ("predator_prey_6", "predator_prey")]
)
def test_the_papers_vmas_envs(tmp_path, env_option, name):
    result, _ = run(
        tmp_path, f"env={env_option}", "env.num_envs=8", "collector.frames_per_batch=400", "total_frames=400"
    )
    assert summary(result)["env"] == name


def test_wildlife_rescue_reports_the_joint_behaviours(tmp_path):
    result, run_dir = run(
        tmp_path,
        "env=wildlife_rescue",
        "env.num_envs=4",
        "collector.frames_per_batch=480",
        "train.frames_per_update=80",
        "eval.episodes=4",
        "eval.interval_frames=480",
        "total_frames=480",
    )
    info = summary(result)
    fractions = [float(info[f"final_eval_{name}"]) for name in ("tiger_tiger", "deer_deer", "cat_cat", "other")]
    assert info["env"] == "wildlife_rescue" and sum(fractions) == pytest.approx(1.0)
    assert {"eval/tiger_tiger", "eval/deer_deer", "eval/cat_cat", "eval/other"} <= scalars(run_dir)
    assert all(f * 4 == round(f * 4) for f in fractions)  # whole episodes of the 4 evaluated


def test_mamujoco_halfcheetah_with_segments(tmp_path):
    pytest.importorskip("gymnasium_robotics")
    result, run_dir = run(
        tmp_path,
        "env=halfcheetah_6x1",
        "env.num_envs=1",
        "collector.frames_per_batch=1000",
        "train.frames_per_update=100",
        "eval.episodes=1",
        "eval.interval_frames=1000",
        "total_frames=1000",
    )
    assert summary(result)["env"] == "halfcheetah_6x1"
    routed = (run_dir / "logs/maddpg_pmic/scalars/pmic/episodes_routed.csv").read_text().split(",")[-1]
    assert float(routed) == 20  # one 1000-step episode routed as twenty 50-step segments


@pytest.mark.parametrize(
    "ablation, present, absent",
    [
        ("pmic.alpha=0", {"train/loss_club"}, {"train/loss_mine"}),
        ("pmic.beta=0", {"train/loss_mine"}, {"train/loss_club"}),
        ("pmic.dual_buffer=false", {"train/loss_mine", "train/loss_club"}, {"pmic/threshold"}),
        ("pmic.mine.bound=dv", {"train/loss_mine", "train/loss_club"}, set()),
        ("pmic.estimator_interval=3", {"train/loss_mine", "train/loss_club"}, set()),
    ],
)
def test_ablation_switches(tmp_path, ablation, present, absent):
    _, run_dir = run(tmp_path, "total_frames=800", ablation)
    logged = scalars(run_dir)
    assert present <= logged and not absent & logged


@pytest.mark.parametrize(
    "override, message",
    [
        ("pmic.alpah=0.1", "error: pmic.alpah: no such option; did you mean pmic.alpha?"),
        ("pmc.alpha=0.1", "error: pmc.alpha: no such option; did you mean pmic.alpha?"),
        ("+pmic.alphaa=0.1", "error: pmic.alphaa: this example has no such option; did you mean pmic.alpha?"),
        ("pmic.alpha=abc", "error: pmic.alpha=abc: expected a number, got 'abc'"),
        ("train.batch_size=1.5", "error: train.batch_size=1.5: expected a whole number, got 1.5"),
        ("env=simple_tagg", "error: env=simple_tagg: no such env config (the choices: cooperative_navigation, "),
        ("env=predator_pray", "error: env=predator_pray: no such env config; did you mean predator_prey or"),
        ("logger=wandbb", "error: logger=wandbb: no such logger config; did you mean wandb? (the choices: csv, none"),
        ("pmic.alpha=-0.1", "error: pmic.alpha must be >= 0, got -0.1"),
        ("train.batch_size=20000", "error: train.batch_size (20000) must not exceed the replay capacity"),
        ("collector.frames_per_batch=300", "error: collector.frames_per_batch (300) must be a multiple of"),
        ("threads=0", "error: threads must be >= 1 or null, got 0"),
        (
            "total_frames=100",
            "error: total_frames (100) must be at least one collector batch (collector.frames_per_batch=400)",
        ),
        ("resume=no_such_run", "error: resume='no_such_run': no such folder"),
        ("resume=.", "error: resume='.' holds no checkpoint"),
        (
            "pmic.warmup=0",
            "error: pmic.warmup: no such option; did you mean pmic.warmup_transitions or pmic.warmup_report_frames?",
        ),
        ("pmic.interval=2", "error: pmic.interval: no such option; did you mean pmic.estimator_interval?"),
        (
            "env.name=no_such_module_x:make_env",
            "error: env.name: 'no_such_module_x:make_env': cannot import no_such_module_x (ModuleNotFoundError: ",
        ),
    ],
)
def test_bad_options_are_refused_with_one_clear_line_and_leave_nothing(tmp_path, override, message):
    result, run_dir = run(tmp_path, override, check=False)
    assert result.returncode == 1
    assert result.stderr.strip().startswith(message) and len(result.stderr.strip().splitlines()) == 1
    assert "_schema" not in result.stderr
    assert not run_dir.exists() and [path.name for path in tmp_path.iterdir()] == []  # no folder left behind


def test_a_total_frames_between_batches_is_rounded_up_and_said(tmp_path):
    result, _ = run(tmp_path, "total_frames=1000")
    assert (
        "note: total_frames=1000 is not a whole number of collector batches (collector.frames_per_batch=400): "
        "the run trains 1200 frames (3 batches)" in result.stdout
    )
    assert summary(result)["frames"] == "1200"


def test_resume_continues_exactly(tmp_path):
    _, straight = run(tmp_path, "total_frames=1600", "checkpoint.interval_frames=800", name="straight")
    _, first = run(tmp_path, "total_frames=800", name="first")
    resumed, _ = run(tmp_path, "total_frames=1600", f"resume={first}", name="ignored")
    assert summary(resumed)["run_dir"] == str(first)  # logs and checkpoints continue in the first run
    a = torch.load(straight / "checkpoints/frames_000000001600/state.pt", weights_only=True)
    b = torch.load(first / "checkpoints/frames_000000001600/state.pt", weights_only=True)
    for part in ("loss", "mi_loss", "policy", "actor_optim", "critic_optim", "mi_optim"):
        assert a[part].keys() == b[part].keys()
        for key in a[part]:
            if isinstance(a[part][key], torch.Tensor):
                torch.testing.assert_close(a[part][key], b[part][key], rtol=0, atol=0, equal_nan=True)
    assert a["eval_history"] == b["eval_history"]
    rows = (first / "logs/maddpg_pmic/scalars/eval/return.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in rows] == ["0", "800", "1600"]  # one curve, no seam
    # resuming with options that change what the run computes: one error line naming the run's values
    refused, _ = run(
        tmp_path,
        "total_frames=2400",
        f"resume={first}",
        "pmic.weights=reward_units",
        "pmic.enabled=false",
        name="x",
        check=False,
    )
    assert refused.returncode != 0 and "Traceback" not in refused.stderr
    assert (
        f"error: resume={str(first)!r}: pmic.enabled=False, pmic.weights=reward_units would change what the run "
        f"computes (the run has pmic.enabled=True, pmic.weights=nats)" in refused.stderr
    )
    # a checkpoint made before runs kept their options: its buffers of another shape, in one line
    state_file = first / "checkpoints/frames_000000001600/state.pt"
    state = torch.load(state_file, weights_only=True)
    del state["config"]
    torch.save(state, state_file)
    refused, _ = run(
        tmp_path, "total_frames=2400", f"resume={first}", "pmic.weights=reward_units", name="z", check=False
    )
    assert f"error: resume={str(first)!r}: Cannot read the replay buffers of checkpoint" in refused.stderr
    assert "club_scale" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
