"""What a run prints off a terminal (a pipe here): plain lines, progress lines instead of a bar, the same
lines in the job's log file, and where a resumed run goes on from."""

from example_runs import run_example, summary


def test_off_a_terminal_a_run_prints_plain_progress_lines_and_its_log_file_holds_them(tmp_path):
    result, run_dir = run_example(tmp_path, "maddpg_pmic", "total_frames=1600", "progress=true")
    printed = result.stdout + result.stderr
    assert "\x1b[" not in printed  # TorchRL's INFO lines without their colour codes
    assert "\r" not in result.stderr and max(map(len, printed.splitlines())) < 1000  # no bar piled up in one line
    assert "progress: 1,600 of 1,600 frames (100 %)" in result.stdout
    log = (run_dir / "maddpg_pmic.log").read_text()  # Hydra's job log: the run's lines, TorchRL's too
    summary_line = next(line for line in result.stdout.splitlines() if line.startswith("summary: "))
    assert summary_line in log and "progress: 1,600 of 1,600 frames" in log
    assert "Initialized LazyTensorStorage" in log


def test_a_resumed_run_says_where_it_goes_on_from_and_a_finished_one_that_it_has_finished(tmp_path):
    _, run_dir = run_example(tmp_path, "maddpg_pmic", "total_frames=800")
    resumed, _ = run_example(tmp_path, "maddpg_pmic", f"resume={run_dir}", "total_frames=1600", tiny=False)
    assert f"resume: resuming from frame 800 of 1,600 ({run_dir})" in resumed.stdout.splitlines()
    again, _ = run_example(tmp_path, "maddpg_pmic", f"resume={run_dir}", tiny=False)
    lines = again.stdout.splitlines()
    assert lines[lines.index(next(line for line in lines if line.startswith("resume: ")))] == (
        f"resume: the run in {run_dir} has finished (1,600 of total_frames=1,600): nothing to train; its summary "
        "follows (a larger total_frames=... trains it further)"
    )
    assert summary(again)["frames"] == "1600"


def test_the_first_line_names_pmics_weights_and_where_they_came_from(tmp_path):
    tuned, _ = run_example(tmp_path, "maddpg_pmic", "env=predator_prey", "total_frames=400", name="tuned")
    assert tuned.stdout.splitlines()[0] == (
        "PMIC: alpha=0.01, beta=0.1: the paper's pair for predator_prey (conf/tuned/predator_prey.yaml)"
    )
    own = ["env.name=torchrl_pmic.envs:make_vmas_env", "+env.kwargs.scenario=simple_spread", "total_frames=400"]
    factory, _ = run_example(tmp_path, "maddpg_pmic", *own, name="factory")
    assert factory.stdout.splitlines()[0] == (
        "PMIC: alpha=0.0001, beta=0.01: those of env=vmas_simple_spread's task file, not tuned for "
        "torchrl_pmic.envs:make_vmas_env: set pmic.alpha= and pmic.beta= for your task (README, 'Choosing alpha "
        "and beta')"
    )
    plain, _ = run_example(tmp_path, "maddpg_pmic", "pmic.enabled=false", "total_frames=400", name="plain")
    assert not any(line.startswith("PMIC:") for line in plain.stdout.splitlines())
