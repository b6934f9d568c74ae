"""Campaigns end to end: compact resume state (all but the main replay, refilled on resume), resume=auto after a
requeue, the resume commit check, and benchmarks/reproduce.py training, stopping at milestones and going on.

What needs no training (the compact export, reproduce.py's refusals and plans) is tested beside the campaign's
module, in benchmarks/reproduction/tests/test_campaign.py."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

pytest.importorskip("hydra")
pytest.importorskip("vmas")

from example_runs import ROOT, TINY, run_example, summary  # noqa: E402
from test_example_parts import example  # noqa: E402

PARTS = ("policy", "loss", "actor_optim", "critic_optim", "mi_loss", "mi_optim")


def run(tmp_path, *overrides, name="run", check=True):
    return run_example(tmp_path, "maddpg_pmic", *overrides, name=name, check=check)


def assert_same_tensors(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key, value in a.items():
        if isinstance(value, torch.Tensor):
            torch.testing.assert_close(value, b[key], rtol=0, atol=0, equal_nan=True)
        elif isinstance(value, dict):
            assert_same_tensors(value, b[key])


def compact_copy(run_dir: Path, destination: Path) -> Path:
    """The run's latest checkpoint without its main replay (``replay/``)."""
    source = run_dir / "checkpoints" / (run_dir / "checkpoints" / "latest").read_text().strip()
    shutil.copytree(source, destination, ignore=shutil.ignore_patterns("replay"))
    return destination


def build(cfg, run_dir, **run_options):
    """examples/maddpg_pmic.py's parts (its builders) and its Run; ``(run, env, policy_explore, replay, stateful)``."""
    from torchrl_pmic.experiments.environments import make_envs
    from torchrl_pmic.experiments.run import Run

    maddpg_example = example("maddpg_pmic")
    env, eval_env = make_envs(cfg)
    policy, policy_explore, loss_module, _, actor_optim, critic_optim = maddpg_example.make_maddpg(env, cfg)
    replay, pmic = maddpg_example.make_replay_and_pmic(env, cfg)
    stateful = {  # the example's checkpoint keys
        "policy": policy_explore,
        "loss": loss_module,
        "actor_optim": actor_optim,
        "critic_optim": critic_optim,
        "mi_loss": pmic.mi_loss,
        "mi_optim": pmic.optimizer,
    }
    assert tuple(stateful) == PARTS
    run = Run(
        cfg,
        run_dir,
        name="maddpg_pmic",
        stateful=stateful,
        replay=replay,
        eval_env=eval_env,
        eval_policy=policy,
        title="t",
        pmic=pmic,
        **run_options,
    )
    return run, env, policy_explore, replay, stateful


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """A PMIC-MADDPG run of 800 frames with its checkpoint there (the tests using it leave it as it is)."""
    return run(tmp_path_factory.mktemp("made"), "total_frames=800", name="first")[1]


def test_a_compact_resume_restores_all_but_the_main_replay_and_refills_it(tmp_path, first):
    from torchrl_pmic.experiments.checkpoint import load_checkpoint
    from torchrl_pmic.experiments.config import load_run_config
    from torchrl_pmic.experiments.environments import make_collector

    compact = compact_copy(first, tmp_path / "compact")
    assert not (compact / "replay").exists() and (compact / "replay_compact.pt").exists()
    saved = torch.load(compact / "state.pt", weights_only=True)

    cfg = load_run_config(first)
    cfg.resume, cfg.total_frames, cfg.progress = str(compact), 2400, False
    run_, env, policy_explore, replay, stateful = build(cfg, tmp_path / "second")
    assert run_.run_dir == tmp_path / "second"  # a compact state continues where it is started, and so do its logs
    assert Path(run_.logger.experiment.log_dir).is_relative_to(tmp_path / "second")
    for key, module in stateful.items():
        assert_same_tensors(module.state_dict(), saved[key])
    assert (run_.frames, run_.updates, run_.eval_history) == (800, saved["updates"], saved["eval_history"])
    torch.testing.assert_close(torch.get_rng_state(), saved["rng"]["torch"], rtol=0, atol=0)
    # D+, D-, the routing state and the transform (its estimators) as the full checkpoint has them; D empty
    reference, _ = example("maddpg_pmic").make_replay_and_pmic(env, cfg)
    load_checkpoint(first, reference)
    assert len(replay) == 0 < len(reference) == saved["replay_len"] == 800
    for side in ("positive", "negative"):
        assert_same_tensors(getattr(replay, side).state_dict(), getattr(reference, side).state_dict())
    assert replay.routing_stats() == reference.routing_stats()
    assert_same_tensors(replay.transform.state_dict(), reference.transform.state_dict())

    routing_before = replay.routing_stats()
    batches = run_.batches(lambda: make_collector(env, policy_explore, cfg))
    data = next(batches)  # the refill comes first: D holds what it held, nothing else moved
    assert len(replay) == 800 and run_.frames == 800 + data.numel()
    assert replay.routing_stats() == routing_before
    assert run_.compact_resumes == [{"frames": 800, "refilled_transitions": 800, "seconds": pytest.approx(0, abs=60)}]
    batches.close()


def export_compact(run_dir: Path, destination: Path) -> None:
    """The run's compact resume state as a campaign exports it (``reproduction.campaign``, imported as the
    scripts of ``benchmarks/`` import it)."""
    code = (
        "import sys; from pathlib import Path; from reproduction.campaign import export_compact; "
        "export_compact(*map(Path, sys.argv[1:]))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT / "benchmarks")}
    subprocess.run([sys.executable, "-c", code, str(run_dir), str(destination)], check=True, env=env, timeout=120)


def test_a_compact_state_resumed_into_a_new_run_directory_continues_its_logs(tmp_path, first):
    from torchrl_pmic.experiments.config import load_run_config

    def rows(run_dir, name):
        return (run_dir / "logs/maddpg_pmic/scalars" / name).read_text().splitlines()

    export_compact(first, tmp_path / "state")
    cfg = load_run_config(first)
    cfg.resume, cfg.total_frames, cfg.progress = str(tmp_path / "state"), 1600, False
    build(cfg, tmp_path / "new")
    for name in ("eval/return.csv", "train/return.csv"):
        assert rows(tmp_path / "new", name) == rows(first, name) and rows(first, name)
    # a directory holding the logs of an earlier attempt (killed after the cut): no row twice, none after the cut
    earlier = tmp_path / "again" / "logs/maddpg_pmic/scalars/eval/return.csv"
    earlier.parent.mkdir(parents=True)
    earlier.write_text("\n".join([*rows(first, "eval/return.csv"), "1200,-1.0"]) + "\n")
    build(cfg, tmp_path / "again")
    assert rows(tmp_path / "again", "eval/return.csv") == rows(first, "eval/return.csv")


def test_resume_auto_continues_a_compact_state_its_curve_without_the_rows_logged_after_it(tmp_path):
    annealing = "exploration.annealing_frames=4000"  # the OU noise's scale: 0.3 -> 0, by 0.03 per 400-frame batch
    _, first = run(tmp_path, "total_frames=800", "resume=auto", annealing, name="job")  # nothing to resume: afresh
    curve = first / "logs/maddpg_pmic/scalars/eval/return.csv"
    with curve.open("a") as handle:  # what a run killed after its checkpoint had logged
        handle.write("1200,-1.0\n")
    shutil.rmtree(next((first / "checkpoints").glob("frames_*")) / "replay")  # as a fresh clone has it
    resumed, _ = run(tmp_path, "total_frames=1600", "resume=auto", annealing, name="job")  # the same, as requeued
    assert "refilled D with 800 transitions" in resumed.stdout
    info = summary(resumed)
    assert info["frames"] == "1600" and info["run_dir"] == str(first)
    assert json.loads(info["compact_resumes"])[0]["refilled_transitions"] == 800
    assert [row.split(",")[0] for row in curve.read_text().splitlines()] == ["0", "800", "1600"]
    # the example's loop anneals the noise per frame it trains on, not per frame the refill collects:
    # at 1600 frames, as an uninterrupted run (0.3 - 4 * 0.03), not as one 800 frames further (0.12)
    state = torch.load(first / "checkpoints/frames_000000001600/state.pt", weights_only=True)
    assert float(state["policy"]["module.1.eps"]) == pytest.approx(0.18, abs=1e-6)


def test_resume_on_other_code_is_refused_unless_forced_and_a_forced_one_is_recorded(tmp_path):
    from torchrl_pmic.experiments.provenance import code_commit

    _, first = run(tmp_path, "total_frames=800", name="first")
    state_file = next((first / "checkpoints").glob("frames_*")) / "state.pt"
    state = torch.load(state_file, weights_only=True)
    assert state["commit"] == code_commit()
    state["commit"] = "0" * 40
    torch.save(state, state_file)
    refused, _ = run(tmp_path, "total_frames=1600", f"resume={first}", name="x", check=False)
    assert refused.returncode != 0 and "Traceback" not in refused.stderr
    assert f"made with the code at commit {'0' * 40}, and this is commit {code_commit()}" in refused.stderr
    assert "resume_force=true" in refused.stderr
    forced, _ = run(tmp_path, "total_frames=1600", f"resume={first}", "resume_force=true", name="y")
    records = json.loads(summary(forced)["forced_resumes"])
    assert records == [{"frames": 800, "from_commit": "0" * 40, "to_commit": code_commit()}]
    assert json.loads((first / "summary.json").read_text())["forced_resumes"] == records


def _composed(*overrides):
    """examples/maddpg_pmic.py's config with ``overrides``, as Hydra composes it (no run)."""
    from hydra import compose, initialize_config_dir

    from torchrl_pmic.experiments.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("maddpg_pmic", overrides=list(overrides))


def test_a_run_killed_between_its_last_checkpoint_and_its_summary_keeps_its_final_evaluation(tmp_path):
    from torchrl_pmic.experiments.environments import make_collector

    metrics = {"tiger_tiger", "deer_deer", "cat_cat", "other"}  # Wildlife Rescue's joint behaviours
    cfg = _composed(
        "env=wildlife_rescue", "env.num_envs=4", "env.max_steps=20", "collector.frames_per_batch=80", "total_frames=80",
        "eval.episodes=4", "eval.interval_frames=80", "checkpoint.interval_frames=0", "progress=false",
    )  # fmt: skip
    first, env, policy_explore, replay, _ = build(cfg, tmp_path / "run")
    for data in first.batches(lambda: make_collector(env, policy_explore, cfg)):
        replay.extend(data.reshape(-1))
        first.end_batch(data, {})  # the last batch: evaluated, then checkpointed
    assert set(first.final_eval) == metrics
    # killed here, before finish(): the campaign runs it once more (resume=auto), with nothing left to train
    cfg.resume = "auto"
    again = build(cfg, tmp_path / "run")[0]
    assert again.done and again.final_eval == first.final_eval
    again.finish()
    written = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert {key: written.get(f"final_eval_{key}") for key in metrics} == {
        key: round(value, 4) for key, value in first.final_eval.items()
    }
    # a checkpoint made before the metrics were kept in it: the final evaluation is made again, the same
    state_file = next((tmp_path / "run" / "checkpoints").glob("frames_*")) / "state.pt"
    state = torch.load(state_file, weights_only=True)
    del state["final_eval"]
    torch.save(state, state_file)
    assert build(cfg, tmp_path / "run")[0].final_eval == first.final_eval


def test_a_loop_left_early_gives_the_stop_signals_back_and_an_ended_one_holds_them_until_finish(tmp_path):
    from torchrl_pmic.experiments.environments import make_collector

    def handlers():
        return {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}

    before = handlers()
    cfg = _composed(
        "env=wildlife_rescue", "env.num_envs=4", "env.max_steps=20", "collector.frames_per_batch=80",
        "total_frames=160", "eval.interval_frames=0", "checkpoint.interval_frames=0", "progress=false",
    )  # fmt: skip
    left, env, policy_explore, replay, _ = build(cfg, tmp_path / "left")
    for data in left.batches(lambda: make_collector(env, policy_explore, cfg)):
        assert handlers() != before  # held while training
        replay.extend(data.reshape(-1))
        left.end_batch(data, {})
        break  # the generator is closed here: finish() may never come
    assert handlers() == before

    ended, env, policy_explore, replay, _ = build(cfg, tmp_path / "ended")
    for data in ended.batches(lambda: make_collector(env, policy_explore, cfg)):
        replay.extend(data.reshape(-1))
        ended.end_batch(data, {})
    assert handlers() != before  # the loop has ended; a signal now must not reach Python's default handler
    ended.finish()
    assert handlers() == before


def test_a_run_records_and_checks_on_resume_the_commit_of_the_repository_it_is_given(tmp_path):
    from torchrl_pmic.experiments.environments import make_collector
    from torchrl_pmic.experiments.provenance import code_commit

    def git(*argv):
        identity = ["-c", "user.name=t", "-c", "user.email=t@example.org"]
        subprocess.run(["git", *identity, *argv], cwd=repo, check=True, capture_output=True)

    repo = tmp_path / "their_code"
    (repo / "torchrl_pmic").mkdir(parents=True)
    (repo / "torchrl_pmic" / "core.py").write_text("x = 1\n")
    git("init", "-q")
    git("add", "-A")
    git("commit", "-qm", "their code")
    cfg = _composed(
        "env=wildlife_rescue", "env.num_envs=4", "env.max_steps=20", "collector.frames_per_batch=80", "total_frames=80",
        "eval.interval_frames=0", "checkpoint.interval_frames=0", "progress=false",
    )  # fmt: skip
    first, env, policy_explore, replay, _ = build(cfg, tmp_path / "run", repository=repo)
    assert first.commit == code_commit(repo) != code_commit()
    for data in first.batches(lambda: make_collector(env, policy_explore, cfg)):
        replay.extend(data.reshape(-1))
        first.end_batch(data, {})  # the last batch: checkpointed
    (repo / "torchrl_pmic" / "core.py").write_text("x = 2\n")
    git("commit", "-qam", "their code, changed")
    code_commit.cache_clear()  # a run reads its commit once; here the repository changed under the same process
    cfg.resume = "auto"
    with pytest.raises(ValueError, match=f"made with the code at commit {first.commit}, and this is commit"):
        build(cfg, tmp_path / "run", repository=repo)


def _task_pids(marker: str) -> list[int]:
    """The submitit task processes (``submitit.core._submit``) whose command line holds ``marker``."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError):
            continue
        if "submitit.core._submit" in cmdline and marker in cmdline:
            pids.append(int(proc.name))
    return pids


def test_a_campaign_started_in_the_background_stops_on_sigterm_with_a_checkpoint_per_run(tmp_path):
    # started as `nohup ... &` starts it (SIGINT ignored), stopped with SIGTERM mid-batch: each run must get one
    # SIGINT (not submitit's controller too, which passes a second on: "stopped at once", no checkpoint) and end
    # its batch with a checkpoint at those frames, which the compact resume state then holds
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    if not Path("/proc").is_dir():
        pytest.skip("finds the sweep's processes through /proc")
    extra = [item for item in TINY if not item.startswith(("eval.interval_frames", "checkpoint.", "progress"))]
    extra = [item if not item.startswith("collector.frames_per_batch") else "collector.frames_per_batch=4000"
             for item in extra]  # fmt: skip
    command = [
        sys.executable, str(ROOT / "benchmarks" / "reproduce.py"), "cooperative_navigation", "--seeds", "0",
        "--frames", "400000", "--milestone", "400000", "--results", str(tmp_path / "results"),
        "--outputs", str(tmp_path / "outputs"), "--extra", *extra,
    ]  # fmt: skip
    campaign = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    outputs = tmp_path / "outputs" / "cooperative_navigation" / "maddpg_and_pmic"

    def frames() -> list[int]:
        logs = [path.read_text().split() for path in outputs.glob("*/logs/*/scalars/train/return.csv")]
        return [int(rows[-1].split(",")[0]) for rows in logs if rows]

    deadline = time.monotonic() + 240
    while not (len(frames()) == 2 and min(frames()) >= 4000):  # both into their second batch
        assert campaign.poll() is None and time.monotonic() < deadline, campaign.stdout.read().decode()[-3000:]
        time.sleep(0.2)
    campaign.send_signal(signal.SIGTERM)
    output = campaign.communicate(timeout=300)[0].decode()
    assert "stopped by KeyboardInterrupt: SIGTERM" in output, output[-3000:]
    logs = "".join(path.read_text() for path in outputs.rglob(".submitit/*/*_log.err"))
    assert logs.count("SIGINT: stopping once this batch's updates finish") == 2, logs[-3000:]
    assert "stopped at once" not in logs, logs[-3000:]
    printed = "".join(path.read_text() for path in outputs.rglob(".submitit/*/*_log.out"))
    continue_with = f"continue with: python {ROOT / 'examples' / 'maddpg_pmic.py'} resume={outputs}/"
    assert printed.count(continue_with) == 2 and "_submit.py" not in printed, printed[-3000:]  # not submitit's script
    meta = json.loads((tmp_path / "results" / "cooperative_navigation" / "experiment.json").read_text())
    for name in ("pmic.enabled=True,seed=0", "pmic.enabled=False,seed=0"):
        stopped_at = meta["frames_done"][f"maddpg_and_pmic/{name}"]
        assert 4000 < stopped_at < 400000 and stopped_at % 4000 == 0  # the end of a batch, not a milestone
        assert (outputs / name / "checkpoints" / f"frames_{stopped_at:012d}").is_dir()
        info = json.loads((tmp_path / "results/cooperative_navigation/resume/maddpg_and_pmic" / name / "resume.json")
                          .read_text())  # fmt: skip
        assert info["frames"] == stopped_at


@pytest.mark.slow
def test_a_preempted_submitit_job_is_requeued_and_continues_exactly(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    if not Path("/proc").is_dir():
        pytest.skip("finds the job's process through /proc")
    schedule = ["total_frames=4000", "checkpoint.interval_frames=400", "checkpoint.keep=20", "threads=1"]
    _, straight = run(tmp_path, *schedule, name="straight")
    sweep = tmp_path / "sweep"
    command = [
        sys.executable,
        str(ROOT / "examples" / "maddpg_pmic.py"),
        "-m",
        "seed=0",
        *TINY,
        *schedule,
        "resume=auto",
        "hydra/launcher=local",
        f"hydra.sweep.dir={sweep}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    sweeper = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    job = sweep / "0"
    deadline = time.monotonic() + 240
    while not (job / "checkpoints" / "frames_000000001200").exists() and time.monotonic() < deadline:
        assert sweeper.poll() is None, sweeper.stdout.read().decode()[-3000:]
        time.sleep(0.05)
    pids = _task_pids(str(sweep))
    assert len(pids) == 1
    os.kill(pids[0], signal.SIGUSR2)  # submitit's preemption signal: checkpoint the submission and requeue it
    output, _ = sweeper.communicate(timeout=300)
    assert sweeper.returncode == 0, output.decode()[-3000:]
    logs = "".join(path.read_text() for path in (sweep / ".submitit").rglob("*_log.*"))
    assert "this job is preempted" in logs and "Requeued" in logs
    assert json.loads((job / "summary.json").read_text())["frames"] == 4000
    a = torch.load(straight / "checkpoints/frames_000000004000/state.pt", weights_only=True)
    b = torch.load(job / "checkpoints/frames_000000004000/state.pt", weights_only=True)
    for part in PARTS:
        assert_same_tensors(a[part], b[part])
    assert a["eval_history"] == b["eval_history"]
    steps = [row.split(",")[0] for row in (job / "logs/maddpg_pmic/scalars/train/return.csv").read_text().split()]
    assert steps == sorted(set(steps), key=int)  # every batch logged once, in order


def _reproduce(tmp_path, *argv):
    """``reproduce.py cooperative_navigation`` with ``argv`` on tiny runs; asserts it succeeded, returns stdout."""
    result = _reproduce_process(tmp_path, *argv)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    return result.stdout


def _reproduce_process(tmp_path, *argv) -> subprocess.CompletedProcess:
    extra = [item for item in TINY if not item.startswith(("eval.interval_frames", "checkpoint.", "progress"))]
    command = [
        sys.executable,
        str(ROOT / "benchmarks" / "reproduce.py"),
        "cooperative_navigation",
        "--results",
        str(tmp_path / "results"),
        "--outputs",
        str(tmp_path / "outputs"),
        *argv,
    ]
    if "--status" not in argv:
        command += ["--extra", *extra]
    return subprocess.run(
        command, capture_output=True, text=True, timeout=600, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )


@pytest.mark.slow
def test_a_campaign_stops_at_a_milestone_and_a_fresh_clone_finishes_it(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("rliable")
    # 45 s hold one or two 800-frame segments of these tiny runs here (about 20 s each), not all five
    out = _reproduce(tmp_path, "--seeds", "0", "--frames", "4000", "--milestone", "800", "--minutes", "0.75")
    assert "stopped: the next milestone (" in out, out[-3000:]
    results = tmp_path / "results" / "cooperative_navigation"
    meta = json.loads((results / "experiment.json").read_text())
    names = ["pmic.enabled=True,seed=0", "pmic.enabled=False,seed=0"]
    assert sorted(meta["frames_done"]) == sorted(f"maddpg_and_pmic/{name}" for name in names)
    cut = meta["frames_done"][f"maddpg_and_pmic/{names[0]}"]
    assert cut in (800, 1600, 2400) and set(meta["frames_done"].values()) == {cut}, meta  # both at one milestone
    assert (meta["runs_planned"], meta["runs_finished"]) == (2, 0)
    written = 0
    for name in names:
        state = results / "resume" / "maddpg_and_pmic" / name
        info = json.loads((state / "resume.json").read_text())
        assert info["frames"] == cut
        written += info["bytes"]
        assert (tmp_path / "outputs/cooperative_navigation/maddpg_and_pmic" / name / "checkpoints/latest").exists()
    assert not (results / "runs").exists()
    assert meta["resume_bytes_written"] == written > 0

    shutil.rmtree(tmp_path / "outputs")  # another machine: only what the repository holds
    status = _reproduce(tmp_path, "--status")
    assert f"{cut} / 4000  compact resume state (resume/)" in status
    out = _reproduce(tmp_path)  # the campaign's settings come from experiment.json
    assert "resuming 2 runs from their committed compact state" in out and "stopped: every run finished" in out, out
    meta = json.loads((results / "experiment.json").read_text())
    assert (meta["runs_planned"], meta["runs_finished"], len(meta["invocations"])) == (2, 2, 2)
    assert not (results / "resume").exists() or not any((results / "resume").rglob("*.pt"))
    for index in ("000", "001"):
        info = json.loads((results / "runs" / index / "summary.json").read_text())
        assert info["frames"] == 4000 and info["compact_resumes"] == [
            {"frames": cut, "refilled_transitions": cut, "seconds": info["compact_resumes"][0]["seconds"]}
        ]
        rows = (results / "runs" / index / "logs/maddpg_pmic/scalars/eval/return.csv").read_text().split()
        # one evaluation per 400-frame batch (eval.interval_frames=400), none twice across the cuts
        assert [int(row.split(",")[0]) for row in rows] == list(range(0, 4001, 400))
    assert (results / "final.csv").exists()
    refused = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "reproduce.py"), "cooperative_navigation", "--frames", "8000",
         "--results", str(tmp_path / "results"), "--outputs", str(tmp_path / "outputs")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert refused.returncode != 0 and "--frames: the campaign of cooperative_navigation under way" in refused.stderr


def _reproduce_killed(tmp_path, *argv, when) -> dict:
    """Starts ``reproduce.py`` (``_reproduce``'s options), SIGKILLs it and its sweep once ``when(stdout so far,
    experiment.json or None)`` holds, as the end of a lease does; returns experiment.json as the kill left it."""
    extra = [item for item in TINY if not item.startswith(("eval.interval_frames", "checkpoint.", "progress"))]
    command = [sys.executable, str(ROOT / "benchmarks" / "reproduce.py"), "cooperative_navigation",
               "--results", str(tmp_path / "results"), "--outputs", str(tmp_path / "outputs"), *argv,
               "--extra", *extra]  # fmt: skip
    log = tmp_path / "killed.log"
    path = tmp_path / "results" / "cooperative_navigation" / "experiment.json"
    with log.open("w") as stdout:
        process = subprocess.Popen(
            command, stdout=stdout, stderr=subprocess.STDOUT, start_new_session=True,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
        )  # fmt: skip
        try:
            deadline = time.time() + 300
            while not when(log.read_text(), json.loads(path.read_text()) if path.exists() else None):
                assert process.poll() is None and time.time() < deadline, log.read_text()[-3000:]
                time.sleep(0.1)
        finally:
            _kill_all_of(tmp_path)  # reproduce.py and its sweep, which runs in a process group of its own
            process.wait()
    return json.loads(path.read_text())


def _kill_all_of(tmp_path) -> None:
    """SIGKILLs every process whose command line names ``tmp_path`` (a campaign's and its sweep's), as a lease's end."""
    for _ in range(50):  # until none is left: a launcher may start a run while the others are killed
        found = []
        for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
            try:
                if str(tmp_path).encode() in cmdline.read_bytes():
                    found.append(int(cmdline.parent.name))
            except OSError:
                continue  # it ended while being read
        for pid in found:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if not found:
            return
        time.sleep(0.1)
    raise AssertionError(f"processes of {tmp_path} still run after 50 rounds of SIGKILL")


def test_an_invocation_killed_from_outside_stays_recorded_and_the_next_one_goes_on(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    # killed before its first sweep ends: it is recorded from its start, as a campaign under way
    meta = _reproduce_killed(
        tmp_path, "--seeds", "0", "--frames", "800", "--milestone", "400", when=lambda out, meta: meta is not None
    )
    (invocation,) = meta["invocations"]
    assert invocation["stopped"].startswith("no end recorded: killed from outside")
    assert (invocation["wall_seconds"], invocation["frames_before"], invocation["frames_after"]) == (0.0, 0, 0)
    assert (meta["frames_per_run"], meta["milestone_frames"], meta["runs_planned"], meta["runs_finished"]) == (
        800, 400, 2, 0
    )  # fmt: skip
    assert not (tmp_path / "results" / "cooperative_navigation" / "experiment.json.partial").exists()
    status = _reproduce(tmp_path, "--status")  # its settings are the campaign's
    assert "cooperative_navigation: frames done of 800 per run (milestones every 400)" in status
    assert "1 invocation(s), 0.0 min recorded, 1 without a recorded end (killed from outside, or running now)" in status
    page = _results_page(tmp_path, tmp_path / "results")
    assert "over 1 invocation(s) of `benchmarks/reproduce.py` (1 without a recorded end: killed from outside" in page


@pytest.mark.slow
def test_an_invocation_killed_after_a_sweep_keeps_that_sweep_and_its_speed(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("rliable")
    # two sweeps per milestone (--parallel 2, two seeds): killed once the second has started
    meta = _reproduce_killed(
        tmp_path, "--seeds", "0,1", "--frames", "400", "--milestone", "400", "--parallel", "2",
        when=lambda out, meta: out.count("\n$ ") + out.startswith("$ ") >= 2,
    )  # fmt: skip
    (invocation,) = meta["invocations"]
    assert invocation["stopped"].startswith("no end recorded") and invocation["wall_seconds"] > 0
    assert meta["seconds_per_frame"]["maddpg_and_pmic"] > 0  # the first sweep's speed, for the next invocation
    assert sorted(meta["frames_done"].values()) == [0, 0, 400, 400]  # seed 0's runs finished their sweep
    out = _reproduce(tmp_path)  # the next invocation finishes what is left
    assert "stopped: every run finished" in out, out[-3000:]
    meta = json.loads((tmp_path / "results" / "cooperative_navigation" / "experiment.json").read_text())
    assert [item["stopped"][:15] for item in meta["invocations"]] == ["no end recorded", "every run finis"]
    assert (meta["runs_planned"], meta["runs_finished"]) == (4, 4)


@pytest.mark.slow  # by default: launches() and the --parallel refusal in benchmarks/reproduction/tests
def test_parallel_caps_the_runs_side_by_side_with_whole_seeds_per_sweep(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("rliable")
    # 4 runs (2 seeds x PMIC on/off), at most 2 side by side: the milestone is one sweep per seed
    out = _reproduce(tmp_path, "--seeds", "0,1", "--frames", "400", "--milestone", "400", "--parallel", "2")
    sweeps = [line for line in out.splitlines() if line.startswith("$ ")]
    assert [line.split()[3] for line in sweeps] == ["seed=0", "seed=1"], sweeps
    assert all("pmic.enabled=true,false" in line and "total_frames=400" in line for line in sweeps)
    meta = json.loads((tmp_path / "results" / "cooperative_navigation" / "experiment.json").read_text())
    assert (meta["runs_planned"], meta["runs_finished"]) == (4, 4)
    assert meta["invocations"][0]["parallel"] == 2
    assert meta["seconds_per_frame"]["maddpg_and_pmic"] > 0  # the whole group's, from each half's share


def _results_page(tmp_path, results: Path) -> str:
    """docs/RESULTS.md as benchmarks/write_results.py writes it from ``results``."""
    page = tmp_path / "RESULTS.md"
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "write_results.py"), "--results", str(results), "--out", str(page)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return page.read_text()


def test_the_results_page_says_how_far_a_campaign_under_way_has_got(tmp_path):
    experiment = tmp_path / "results" / "predator_prey"
    experiment.mkdir(parents=True)
    meta = {
        "frames_per_run": 4_000_000,
        "milestone_frames": 500_000,
        "runs_planned": 10,
        "runs_finished": 0,
        "frames_done": {f"maddpg_and_pmic/seed={seed}": 1_000_000 + 500_000 * (seed % 2) for seed in range(10)},
        "invocations": [{}, {}],
    }
    (experiment / "experiment.json").write_text(json.dumps(meta))
    section = _results_page(tmp_path, tmp_path / "results").split("## Predator-Prey, 3 predators")[1].split("##")[0]
    assert (
        "Campaign under way: 0 of 10 runs finished at 4000000 frames; every run at 1000000 frames or more "
        "(milestones every 500000), over 2 invocation(s)" in section
    )
    assert "Not yet run" not in section


def test_the_results_page_says_when_reused_runs_were_replaced_by_a_campaign(tmp_path):
    results = tmp_path / "results"
    (results / "exploration").mkdir(parents=True)
    (results / "predator_prey").mkdir()
    (results / "exploration" / "experiment.json").write_text(
        json.dumps({"frames_per_run": 480_000, "seeds": "0,1,2", "runs": 3, "launcher": "local",
                    "wall_seconds": 700.0, "commands": ["python benchmarks/reproduce.py exploration"]})
    )  # fmt: skip
    (results / "exploration" / "final.csv").write_text(
        "configuration,seeds,final_mean,final_mean_ci_low,final_mean_ci_high,final_iqm,final_iqm_ci_low,"
        "final_iqm_ci_high\npmic.enabled=False,5,3.12,1.88,4.38,3.12,1.56,4.90\n"
    )
    (results / "predator_prey" / "experiment.json").write_text(
        json.dumps({"frames_per_run": 4_000_000, "milestone_frames": 500_000, "runs_planned": 10, "runs_finished": 0,
                    "frames_done": {"a": 1_000_000}, "invocations": [{}]})
    )  # fmt: skip
    section = _results_page(tmp_path, results).split("## MADDPG's exploration noise")[1].split("\n## ")[0]
    assert (
        "The rows reused from `predator_prey` (now a campaign of 4000000 frames per run) are its earlier "
        "480000-frame runs, no longer in `benchmarks/results/`" in section
    )


def _tree_bytes(folder: Path) -> dict[str, bytes]:
    return {path.relative_to(folder).as_posix(): path.read_bytes() for path in folder.rglob("*") if path.is_file()}


@pytest.mark.slow  # by default: its plan and refusals on a campaign that trains nothing (benchmarks/reproduction/tests)
def test_seeds_added_to_a_finished_campaign_train_beside_its_runs_and_leave_them_alone(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("rliable")
    out = _reproduce(tmp_path, "--seeds", "0", "--frames", "400", "--milestone", "400")
    assert "stopped: every run finished" in out, out[-3000:]
    results = tmp_path / "results" / "cooperative_navigation"
    before = {index: _tree_bytes(results / "runs" / index) for index in ("000", "001")}

    refused = _reproduce_process(tmp_path, "--seeds", "0,1")
    assert refused.returncode != 0 and "--add-seeds adds seeds to it" in refused.stderr
    refused = _reproduce_process(tmp_path, "--add-seeds", "1,0")
    assert refused.returncode != 0
    assert "error: --add-seeds 1,0: the campaign of cooperative_navigation has seeds 0 already (repeated: 0)" in (
        refused.stderr
    )

    out = _reproduce(tmp_path, "--add-seeds", "1")
    assert "stopped: every run finished" in out, out[-3000:]
    sweeps = [line for line in out.splitlines() if line.startswith("$ ")]
    assert len(sweeps) == 1 and " seed=1 " in sweeps[0], sweeps  # only the new seed trains
    assert {index: _tree_bytes(results / "runs" / index) for index in ("000", "001")} == before
    for index, enabled in (("002", "True"), ("003", "False")):  # planned after the campaign's own runs
        overrides = (results / "runs" / index / ".hydra" / "overrides.yaml").read_text()
        assert "seed=1" in overrides and f"pmic.enabled={enabled.lower()}" in overrides.lower()
    meta = json.loads((results / "experiment.json").read_text())
    assert (meta["seeds"], [item["seeds"] for item in meta["added_seeds"]]) == ("0", ["1"])
    assert (meta["runs_planned"], meta["runs_finished"]) == (4, 4)
    # the command as given, its --extra overrides (the tiny run's) included
    assert " --seeds 0 --frames 400 --milestone 400 --add-seeds 1 --extra " in meta["commands"][-1]
    status = _reproduce(tmp_path, "--status")  # later invocations know the added seeds without being told
    assert "4 of 4 runs finished" in status and "seed=1" in status
    again = _reproduce(tmp_path, "--add-seeds", "1")  # the same command once more: nothing new to train
    assert "stopped: every run finished" in again and "$ " not in again
    assert len(json.loads((results / "experiment.json").read_text())["added_seeds"]) == 1


@pytest.mark.slow
def test_the_qmix_gate_is_a_campaign_of_the_qmix_example(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    pytest.importorskip("rliable")
    extra = [item for item in TINY if not item.startswith(("eval.interval_frames", "checkpoint.", "progress"))]
    command = [sys.executable, str(ROOT / "benchmarks" / "reproduce.py"), "qmix_gate", "--seeds", "0", "--frames",
               "400", "--milestone", "400", "--results", str(tmp_path / "results"), "--outputs",
               str(tmp_path / "outputs"), "--extra", *extra]  # fmt: skip
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=600, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    (sweep,) = [line for line in result.stdout.splitlines() if line.startswith("$ ")]
    assert "examples/qmix_pmic.py -m seed=0 env=predator_prey pmic.enabled=false" in sweep
    run = tmp_path / "results" / "qmix_gate" / "runs" / "000"
    assert json.loads((run / "summary.json").read_text())["mixer"] == "qmix"
    assert (run / "logs" / "qmix_pmic" / "scalars" / "eval" / "return.csv").exists()
