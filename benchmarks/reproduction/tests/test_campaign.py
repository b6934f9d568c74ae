"""The campaign's module and benchmarks/reproduce.py where nothing trains: the compact export interrupted
anywhere, and the invocations refused before training (earlier sweeps, checkpoints off, budgets, plans)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from reproduction import campaign
from reproduction.paper import EXPERIMENTS

ROOT = Path(__file__).resolve().parents[3]


def _reproduce(tmp_path, *argv):
    """``benchmarks/reproduce.py *argv`` on results and outputs under ``tmp_path``: its completed process."""
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "reproduce.py"), *argv, "--results", str(tmp_path / "results"),
         "--outputs", str(tmp_path / "outputs")],
        capture_output=True, text=True,
    )  # fmt: skip


def _fake_run(run_dir: Path, frames: int) -> Path:
    """A run directory whose latest checkpoint is at ``frames``, with an evaluation CSV (nothing trained)."""
    checkpoint = run_dir / "checkpoints" / f"frames_{frames:012d}"
    checkpoint.mkdir(parents=True)
    torch.save({"frames": frames, "commit": "c" * 40, "logger": None}, checkpoint / "state.pt")
    torch.save({"_transforms": []}, checkpoint / "replay_compact.pt")
    (run_dir / "checkpoints" / "latest").write_text(checkpoint.name)
    log = run_dir / "logs/maddpg_pmic/scalars/eval/return.csv"
    log.parent.mkdir(parents=True)
    log.write_text("".join(f"{step},-1.0\n" for step in range(0, frames + 1, 400)))
    return run_dir


def test_an_interrupted_compact_export_leaves_the_former_state_or_the_new_one_whole(tmp_path, monkeypatch):
    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    destination = tmp_path / "resume" / "run"
    campaign.export_compact(_fake_run(tmp_path / "a", 800), destination)
    later = _fake_run(tmp_path / "b", 1600)
    with monkeypatch.context() as patch:  # killed while it writes the new state
        patch.setattr(campaign, "truncate_csv_logs", killed)
        with pytest.raises(KeyboardInterrupt):
            campaign.export_compact(later, destination)
    assert campaign.resume_frames(destination) == 800
    assert {"state.pt", "replay_compact.pt", "logs"} <= {path.name for path in destination.iterdir()}

    rename = os.rename

    def killed_after_moving_the_former_away(source, target):
        rename(source, target)
        if Path(target).name.endswith(".old"):
            raise KeyboardInterrupt

    with monkeypatch.context() as patch:  # killed between its two renames: the next reader completes it
        patch.setattr(campaign.os, "rename", killed_after_moving_the_former_away)
        with pytest.raises(KeyboardInterrupt):
            campaign.export_compact(later, destination)
    assert campaign.resume_frames(destination) == 1600
    rows = (destination / "logs/maddpg_pmic/scalars/eval/return.csv").read_text().split()
    assert [row.split(",")[0] for row in rows] == ["0", "400", "800", "1200", "1600"]
    assert [path.name for path in destination.parent.iterdir()] == ["run"]  # nothing left beside it

    campaign.export_compact(_fake_run(tmp_path / "c", 2400), destination)
    assert campaign.resume_frames(destination) == 2400
    assert [path.name for path in destination.parent.iterdir()] == ["run"]


def test_a_sweep_from_before_campaigns_is_kept_unless_restart_is_asked_for(tmp_path):
    experiment = tmp_path / "results" / "predator_prey"
    (experiment / "runs" / "000").mkdir(parents=True)
    (experiment / "experiment.json").write_text(json.dumps({"frames_per_run": 480_000, "commit": "f774478"}))
    (experiment / "final.csv").write_text("configuration,final_mean\n")
    refused = _reproduce(tmp_path, "predator_prey", "--frames", "4000000")
    assert refused.returncode != 0
    assert "holds a sweep made before campaigns (480000 frames per run, commit f774478); pass --restart" in (
        refused.stderr
    )
    assert (experiment / "runs" / "000").is_dir() and (experiment / "final.csv").exists()  # nothing deleted


def test_a_campaign_without_checkpoints_is_refused_before_training(tmp_path):
    refused = _reproduce(tmp_path, "predator_prey", "--extra", "train.tau=0.01", "checkpoint.enabled=False")
    assert refused.returncode != 0
    assert "error: --extra checkpoint.enabled=False: a campaign's runs stop at each milestone" in refused.stderr
    assert "Leave checkpoint.enabled out of --extra" in refused.stderr
    assert not (tmp_path / "outputs").exists() and not (tmp_path / "results").exists()  # nothing trained or written


def test_an_experiment_reusing_runs_of_another_budget_is_refused_before_training(tmp_path):
    reused = tmp_path / "results" / "predator_prey"
    reused.mkdir(parents=True)
    (reused / "experiment.json").write_text(json.dumps({"frames_per_run": 4_000_000, "milestone_frames": 500_000}))
    refused = _reproduce(tmp_path, "exploration", "--frames", "480000")
    assert refused.returncode != 0
    assert "exploration reuses predator_prey's runs, which have 4000000 frames per run, not 480000" in refused.stderr
    assert not (tmp_path / "outputs").exists()  # nothing trained


def test_finished_run_data_counts_only_for_the_planned_run_it_belongs_to(tmp_path):
    run = campaign.plan_runs(EXPERIMENTS["predator_prey"][1], "0,1")[1]
    experiment = tmp_path / "results" / "predator_prey"
    (experiment / "runs" / "001" / ".hydra").mkdir(parents=True)
    (experiment / "experiment.json").write_text(
        json.dumps({"frames_per_run": 4000, "milestone_frames": 800, "seeds": "0,1", "extra": []})
    )
    (experiment / "runs" / "001" / "summary.json").write_text(json.dumps({"frames": 4000}))
    overrides = experiment / "runs" / "001" / ".hydra" / "overrides.yaml"

    def status_of_run_1():
        out = _reproduce(tmp_path, "predator_prey", "--status")
        assert out.returncode == 0, out.stderr[-2000:]
        return next(line for line in out.stdout.splitlines() if line.strip().startswith("1 "))

    # data of another run of the plan (another seed) at runs/001: not this run's
    other = [item.replace("seed=", "seed=1") if item.startswith("seed=") else item for item in run.overrides]
    overrides.write_text("".join(f"- {item}\n" for item in ["env=predator_prey", *other]))
    assert "      0 / 4000" in status_of_run_1()
    overrides.write_text("".join(f"- {item}\n" for item in ["env=predator_prey", *run.overrides]))
    assert "   4000 / 4000" in status_of_run_1()


def test_runs_launched_one_at_a_time_are_budgeted_at_the_speed_of_a_run_alone(tmp_path):
    ahead, behind = campaign.plan_runs(
        EXPERIMENTS["predator_prey"][1], "0"
    )  # behind unevenly: one at 800 frames, one at 0
    outputs = tmp_path / "outputs" / "predator_prey" / ahead.group
    _fake_run(outputs / ahead.name, 800)
    experiment = tmp_path / "results" / "predator_prey"
    experiment.mkdir(parents=True)
    meta = {"frames_per_run": 4000, "milestone_frames": 800, "seeds": "0", "extra": [], "groups": [ahead.group]}
    # the group's sweep (its runs side by side) measured fast, a run of it alone slow: 800 frames take 800 s
    meta |= {"seconds_per_frame": {ahead.group: 1e-6}, "seconds_per_frame_alone": {ahead.group: 1.0}}
    (experiment / "experiment.json").write_text(json.dumps(meta))
    refused = _reproduce(tmp_path, "predator_prey", "--minutes", "0.1")
    assert refused.returncode != 0
    assert f"error: --minutes 0.1: a segment of {behind.key} alone (800 frames) takes about 13 min" in refused.stderr
    assert not (outputs / behind.name).exists()  # nothing launched


def test_a_run_alone_never_timed_alone_is_budgeted_at_one_sweeps_part_of_the_group(tmp_path):
    runs = campaign.plan_runs(EXPERIMENTS["predator_prey"][1], "0,1")
    behind = runs[-1]  # seed 1's second run at 0 frames, every other run at 800: it is launched alone
    outputs = tmp_path / "outputs" / "predator_prey" / behind.group
    for run in runs[:-1]:
        _fake_run(outputs / run.name, 800)
    experiment = tmp_path / "results" / "predator_prey"
    experiment.mkdir(parents=True)
    meta = {"frames_per_run": 4000, "milestone_frames": 800, "seeds": "0,1", "extra": [], "groups": [behind.group]}
    # the group's four runs took 1 s per frame in sweeps of two (--parallel 2): one sweep, 0.5 s per frame, bounds
    # a run alone (not the whole group's time, 800 s for 800 frames)
    meta |= {"seconds_per_frame": {behind.group: 1.0}}
    (experiment / "experiment.json").write_text(json.dumps(meta))
    refused = _reproduce(tmp_path, "predator_prey", "--minutes", "0.1", "--parallel", "2")
    assert refused.returncode != 0
    assert f"error: --minutes 0.1: a segment of {behind.key} alone (800 frames) takes about 7 min" in refused.stderr
    assert not (outputs / behind.name).exists()  # nothing launched


def test_a_groups_first_segment_is_estimated_from_the_slowest_group_timed_per_run(tmp_path):
    runs = {run.group: run for run in campaign.plan_runs(EXPERIMENTS["wildlife_rescue"][1], "0")}
    outputs = tmp_path / "outputs" / "wildlife_rescue"
    for group in ("maddpg", "pmic_maddpg"):  # at the milestone; maximise_only's run has not started
        _fake_run(outputs / group / runs[group].name, 800)
    experiment = tmp_path / "results" / "wildlife_rescue"
    experiment.mkdir(parents=True)
    meta = {"frames_per_run": 4000, "milestone_frames": 800, "seeds": "0", "extra": [], "groups": list(runs)}
    meta |= {"seconds_per_frame": {"maddpg": 0.5, "pmic_maddpg": 1.0}}  # one run each: 800 frames in 400 s, 800 s
    (experiment / "experiment.json").write_text(json.dumps(meta))
    refused = _reproduce(tmp_path, "wildlife_rescue", "--minutes", "0.1")
    assert refused.returncode != 0
    assert (
        "error: --minutes 0.1: a segment of maximise_only (800 frames per run) takes about 13 min here at "
        "pmic_maddpg's last speed per run (maximise_only has no sweep timed yet)" in refused.stderr
    ), refused.stderr[-2000:]
    assert not (outputs / "maximise_only").exists()  # nothing launched


def _committed(results: Path, name: str, per_frame: dict[str, float], runs: int, **meta) -> None:
    """A committed experiment.json of ``name``: each group's seconds per frame, ``runs`` runs per group."""
    done = {f"{group}/x,seed={seed}": 800 for group in per_frame for seed in range(runs)}
    (results / name).mkdir(parents=True)
    meta = {"frames_per_run": 1_000_000, "frames_done": done, "seconds_per_frame": per_frame, "extra": [], **meta}
    (results / name / "experiment.json").write_text(json.dumps(meta))


def test_an_experiments_first_segment_is_estimated_from_a_committed_one_on_its_task_and_machine(tmp_path):
    results, here = tmp_path / "results", campaign.this_machine()
    # wildlife_rescue's pmic_maddpg: 5 runs side by side at 0.01 s per frame, 0.002 per run: the slowest per run
    _committed(results, "wildlife_rescue", {"maddpg": 0.005, "pmic_maddpg": 0.01}, 5, invocations=[{"machine": here}])
    _committed(results, "predator_prey", {"maddpg_and_pmic": 1.0}, 5, invocations=[{"machine": here}])  # other task
    refused = _reproduce(tmp_path, "no_tuning_wildlife_rescue", "--seeds", "0", "--frames", "1000000", "--minutes", "1")
    assert refused.returncode != 0
    # no_tuning's one run: 0.002 s per frame x 500000 frames = 1000 s
    assert (
        "error: --minutes 1: a segment of no_tuning (500000 frames per run) takes about 17 min here at "
        "wildlife_rescue's pmic_maddpg's speed per run, committed on this task and machine (no group of "
        "no_tuning_wildlife_rescue timed yet)" in refused.stderr
    ), refused.stderr[-2000:]
    assert not (tmp_path / "outputs" / "no_tuning_wildlife_rescue").exists()  # nothing launched
    assert campaign.committed_speed_per_run(results, "no_tuning_wildlife_rescue", []) == (
        pytest.approx(0.002),
        "wildlife_rescue's pmic_maddpg",
    )
    # other --extra overrides, or timed on another machine (or partly): no estimate from it
    assert campaign.committed_speed_per_run(results, "no_tuning_wildlife_rescue", ["env.num_envs=8"]) is None
    for machines in (["another machine"], [here, "another machine"]):
        (results / "wildlife_rescue" / "experiment.json").unlink()
        (results / "wildlife_rescue").rmdir()
        invocations = [{"machine": machine} for machine in machines]
        _committed(results, "wildlife_rescue", {"pmic_maddpg": 0.01}, 5, invocations=invocations)
        assert campaign.committed_speed_per_run(results, "no_tuning_wildlife_rescue", []) is None


def test_parallel_below_the_runs_of_one_seed_is_refused_before_training(tmp_path):
    refused = _reproduce(tmp_path, "predator_prey", "--seeds", "0", "--frames", "800", "--parallel", "1")
    assert refused.returncode != 0
    assert "error: --parallel 1: a sweep holds whole seeds, and a seed of maddpg_and_pmic has 2 runs" in refused.stderr
    assert not (tmp_path / "outputs" / "predator_prey" / "maddpg_and_pmic").exists()  # nothing launched


def test_a_sweep_holds_whole_seeds_at_most_parallel_runs_and_a_seed_partly_behind_goes_run_by_run():
    runs = campaign.plan_runs({"g": ["pmic.enabled=true,false"]}, "0,1,2,3,4")  # 2 runs per seed
    assert campaign.launches(runs, runs, 5) == [("0,1", None), ("2,3", None), ("4", None)]
    assert campaign.launches(runs, runs, 2) == [(seed, None) for seed in "01234"]
    assert campaign.launches(runs, runs, None) == [("0,1,2,3,4", None)]
    # seed 3's PMIC run is ahead (a fresh clone's): its other run alone, after the sweeps of whole seeds
    ahead = next(run for run in runs if run.name == "pmic.enabled=True,seed=3")
    behind = [run for run in runs if run is not ahead]
    alone = next(run for run in runs if run.name == "pmic.enabled=False,seed=3")
    assert campaign.launches(runs, behind, 4) == [("0,1", None), ("2,4", None), (None, alone)]
    assert [run.name for run in campaign.of_seeds(runs, "4")] == [
        "pmic.enabled=True,seed=4",
        "pmic.enabled=False,seed=4",
    ]


def test_seeds_added_to_a_campaign_are_planned_after_its_runs_and_seeds_it_has_are_refused(tmp_path):
    groups = EXPERIMENTS["cooperative_navigation"][1]
    for run in campaign.plan_runs(groups, "0"):  # the campaign: seed 0, finished at 400 frames
        run_dir = _fake_run(tmp_path / "outputs" / "cooperative_navigation" / run.group / run.name, 400)
        (run_dir / "summary.json").write_text(json.dumps({"frames": 400}))
    experiment = tmp_path / "results" / "cooperative_navigation"
    experiment.mkdir(parents=True)
    meta = {"frames_per_run": 400, "milestone_frames": 400, "seeds": "0", "extra": [], "groups": list(groups)}
    (experiment / "experiment.json").write_text(json.dumps(meta))

    refused = _reproduce(tmp_path, "cooperative_navigation", "--seeds", "0,1")
    assert refused.returncode != 0 and "has '0', got '0,1'" in refused.stderr
    assert "--add-seeds adds seeds to it" in refused.stderr
    refused = _reproduce(tmp_path, "cooperative_navigation", "--add-seeds", "1,0")
    assert refused.returncode != 0
    assert "error: --add-seeds 1,0: the campaign of cooperative_navigation has seeds 0 already (repeated: 0)" in (
        refused.stderr
    )

    def status(*argv: str) -> list[str]:
        result = _reproduce(tmp_path, "cooperative_navigation", *argv, "--status")
        assert result.returncode == 0, result.stderr[-3000:]
        return [line.split() for line in result.stdout.splitlines()[1:-1]]

    rows = [["0", "maddpg_and_pmic", "pmic.enabled=True,seed=0", "400", "/", "400", "finished", "(outputs/)"],
            ["1", "maddpg_and_pmic", "pmic.enabled=False,seed=0", "400", "/", "400", "finished", "(outputs/)"],
            ["2", "maddpg_and_pmic", "pmic.enabled=True,seed=1", "0", "/", "400", "not", "started"],
            ["3", "maddpg_and_pmic", "pmic.enabled=False,seed=1", "0", "/", "400", "not", "started"]]  # fmt: skip
    assert status("--add-seeds", "1") == rows  # the campaign's runs keep their indices; the new ones come after
    meta["added_seeds"] = [{"seeds": "1", "added": "2026-12-24T00:00:00+00:00", "commit": "c" * 40}]
    (experiment / "experiment.json").write_text(json.dumps(meta))
    assert status() == rows  # a later invocation knows the added seeds without being told
    assert status("--add-seeds", "1") == rows  # and the same --add-seeds again adds nothing


_RUN_THAT_CHECKPOINTS_ON_SIGINT = """
import pathlib, signal, sys, time
stop = []
signal.signal(signal.SIGINT, lambda *args: stop.append(1))
pathlib.Path(sys.argv[1]).write_text("")
while not stop:
    time.sleep(0.01)
time.sleep(0.5)  # a checkpoint being written after the launcher has gone
pathlib.Path(sys.argv[2]).write_text("checkpoint")
"""


def test_a_stopped_sweep_passes_sigint_to_its_runs_and_waits_for_their_checkpoints(tmp_path, monkeypatch):
    ready, saved = tmp_path / "ready", tmp_path / "saved"
    # the launcher dies of the SIGINT at once (its handler set: a shell's background job inherits SIGINT ignored);
    # its run, its child, ends its batch and writes its checkpoint
    launcher = (
        f"import signal, subprocess, sys, time; signal.signal(signal.SIGINT, signal.default_int_handler); "
        f"subprocess.Popen([sys.executable, '-c', {_RUN_THAT_CHECKPOINTS_ON_SIGINT!r}, {str(ready)!r}, "
        f"{str(saved)!r}]); time.sleep(60)"
    )
    real_sleep = campaign.time.sleep

    class CtrlCOnceTheRunIsUp:  # reproduce's clock, with a Ctrl-C while the sweep is running
        time = staticmethod(campaign.time.time)
        interrupted = False

        def sleep(self, seconds):
            if not self.interrupted and ready.exists():
                self.interrupted = True
                raise KeyboardInterrupt
            real_sleep(min(seconds, 0.05))

    monkeypatch.setattr(campaign, "time", CtrlCOnceTheRunIsUp())
    with pytest.raises(KeyboardInterrupt):
        campaign.launch([sys.executable, "-c", launcher], deadline=None)
    assert saved.read_text() == "checkpoint"  # launch came back only once the run had written it


def test_sigterm_stops_a_campaign_as_ctrl_c_does():
    import signal

    former = signal.getsignal(signal.SIGTERM)
    try:
        campaign.stop_on_sigterm()
        with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100):
                campaign.time.sleep(0.01)
    finally:
        signal.signal(signal.SIGTERM, former)
