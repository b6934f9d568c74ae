"""The departures from the paper as a user runs them: pmic.weights=reward_scale with pmic.positive_ties,
and the warm-up report (pmic.warmup_report_frames) of a run whose D+ never reaches its warm-up."""

import json
import re

import pytest
from example_runs import run_example, summary

pytest.importorskip("hydra")
pytest.importorskip("vmas")


def csv_values(run_dir, name):
    rows = (run_dir / "logs/maddpg_pmic/scalars" / f"{name}.csv").read_text().splitlines()
    return [float(row.split(",")[1]) for row in rows]


def test_reward_scale_weights_and_the_tie_rule_run_and_log_the_reward_scale(tmp_path):
    result, run_dir = run_example(
        tmp_path,
        "maddpg_pmic",
        "total_frames=1600",
        "pmic.weights=reward_scale",
        "pmic.positive_ties=replace_oldest",
    )
    assert summary(result)["frames"] == "1600"
    scales = csv_values(run_dir, "train/pmic_reward_scale")
    assert scales and all(scale > 0 for scale in scales)
    assert any(value != 0 for value in csv_values(run_dir, "train/pmic_bonus"))
    assert "pmic_inactive" not in json.loads((run_dir / "summary.json").read_text())


def test_a_warm_up_that_stalls_is_reported_on_the_bar_line_and_in_the_summary(tmp_path):
    result, run_dir = run_example(
        tmp_path,
        "maddpg_pmic",
        "total_frames=1200",
        "pmic.warmup_transitions=100000",  # more than D+ (100 transitions) can ever hold
        "pmic.warmup_report_frames=800",
    )
    notes = re.findall(
        r"note: PMIC inactive: D\+ holds (\d+) of its 100000 warm-up transitions after (\d+) frames", result.stdout
    )
    assert len(notes) == 2  # once when the report is due (not at 400 frames), once at the end
    assert [frames for _, frames in notes] == ["800", "1200"]
    inactive = json.loads((run_dir / "summary.json").read_text())["pmic_inactive"]
    assert inactive == {"positive_transitions": int(notes[-1][0]), "warmup_transitions": 100000, "frames": 1200}
    assert 0 < inactive["positive_transitions"] <= 100
    assert json.loads(summary(result)["pmic_inactive"]) == inactive
    assert not any(csv_values(run_dir, "train/pmic_bonus"))  # the bonus never switched on
