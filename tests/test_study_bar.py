"""The study's bar, checked from run records: paired gaps, the plateau rule, each condition, and the CLI."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from lib.registry import REPO_ROOT
from lib.study import reproduce
from lib.study.bar import bar_table, check_bar, paired_gap, plateau_gain
from lib.study.reproduce import Budget, record_path
from lib.study.studies import BAR_ROWS
from lib.utils.errors import ConfigError

FLAT = {"2": 40.0, "4": 60.0, "6": 64.0, "8": 65.0, "10": 64.5, "12": 64.8}  # last third (10, 12) <= 65.0
RISING = {"2": 40.0, "4": 50.0, "6": 55.0, "8": 58.0, "10": 60.0, "12": 63.0}  # 63 - 58 = +5


def test_plateau_gain_compares_the_last_third_with_everything_before() -> None:
    assert plateau_gain(FLAT) == pytest.approx(-0.2)
    assert plateau_gain(RISING) == pytest.approx(5.0)
    assert plateau_gain({"12": 3.0, "2": 1.0, "4": 2.0}) == pytest.approx(1.0)  # sorted by epoch, not by key text
    with pytest.raises(ConfigError, match="two evaluations"):
        plateau_gain({"12": 50.0})


def test_paired_gap_uses_only_common_seeds() -> None:
    gap = paired_gap({0: 70.0, 1: 72.0, 5: 99.0}, {0: 60.0, 1: 66.0, 2: 10.0})
    assert gap.seeds == (0, 1) and gap.mean == pytest.approx(8.0) and str(gap) == "+8.0 (2 seeds)"
    assert paired_gap({0: 1.0}, {1: 1.0}).mean is None


def _write(variant, seed: int, test: float, holdout: float, val_auc: dict, rules: dict | None = None) -> None:
    record = {"variant": dataclasses.asdict(variant), "seed": seed, "budget": dataclasses.asdict(Budget()),
              "chosen_epoch": 12, "val_auc": val_auc, "test": {"auc": test}, "holdout": {"auc": holdout}}
    if rules:
        record["rules"] = rules
    path = record_path(variant, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))


@pytest.fixture()
def records(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple:
    """Factor-4 rows, three seeds: baseline 60 test / 50 held-out, no_counterfactual +2 / +1, CMRTrack +6 / +3;
    the baseline's val curves flat; ``last_epoch`` scored for seeds 0 and 1 only, with CMRTrack 1 point ahead."""
    monkeypatch.setattr(reproduce, "RESULTS_DIR", tmp_path / "results")
    baseline, ablation, full = BAR_ROWS["search factor 4"]
    for seed in range(3):
        for variant, gain, held_out in ((baseline, 0.0, 0.0), (ablation, 2.0, 1.0), (full, 6.0, 3.0)):
            rules = None if seed == 2 else {"last_epoch": {"epoch": 12, "test": {"auc": 60.0 + gain / 6.0}}}
            _write(variant, seed, 60.0 + gain + seed, 50.0 + held_out, FLAT, rules)
    return baseline, ablation, full


def test_the_bar_holds_for_a_large_enough_gain_and_each_condition_can_fail(records: tuple) -> None:
    baseline, ablation, full = records
    check = check_bar("search factor 4", records, Budget(), None, "test")
    assert check.full_vs_baseline.mean == pytest.approx(6.0) and check.full_vs_baseline.seeds == (0, 1, 2)
    assert check.full_vs_ablation.mean == pytest.approx(4.0) and check.ablation_vs_baseline.mean == pytest.approx(2.0)
    assert check.met and all(check.conditions.values())
    held_out = check_bar("search factor 4", records, Budget(), None, "holdout")
    assert held_out.full_vs_baseline.mean == pytest.approx(3.0) and not held_out.met
    assert [name for name, ok in held_out.conditions.items() if not ok] == ["+5 over >= 3 seeds"]
    assert not check_bar("search factor 4", records, Budget(), None, "test", margin=6.5).met
    assert not check_bar("search factor 4", records, Budget(), None, "test", min_seeds=4).met
    # a rule scored for two seeds only: compared on those two, too few for the margin's three
    rule = check_bar("search factor 4", records, Budget(), "last_epoch", "test")
    assert rule.full_vs_baseline.seeds == (0, 1) and rule.full_vs_baseline.mean == pytest.approx(1.0)
    _write(baseline, 1, 60.0 + 1, 50.0, RISING)  # one baseline run still rising
    rising = check_bar("search factor 4", records, Budget(), None, "test")
    assert rising.plateau_gains[1] == pytest.approx(5.0)
    assert [name for name, ok in rising.conditions.items() if not ok] == ["plateau"]
    _write(ablation, 0, 59.0, 50.0, FLAT)  # the ablation below the baseline for one seed: mean +1.0, still above
    one_below = check_bar("search factor 4", records, Budget(), None, "test")
    assert one_below.ablation_vs_baseline.mean == pytest.approx(1.0)
    assert one_below.conditions["both above the baseline"]
    for seed in range(3):
        _write(ablation, seed, 70.0, 50.0, FLAT)  # the ablation above the full model
    failed = check_bar("search factor 4", records, Budget(), None, "test").conditions
    assert not failed["above w/o cf"] and failed["both above the baseline"]


def test_the_larger_val_benchmark_decides_the_plateau_where_every_baseline_run_has_it(records: tuple) -> None:
    baseline = records[0]
    for seed in range(3):
        _write(baseline, seed, 60.0 + seed, 50.0, RISING, {"large_val": {"large_val_auc": FLAT, "epoch": 8}})
    check = check_bar("search factor 4", records, Budget(), None, "test")
    assert check.plateau_gains[0] == pytest.approx(5.0) and check.large_val_gains[0] == pytest.approx(-0.2)
    assert check.conditions["plateau"] and check.met
    _write(baseline, 2, 62.0, 50.0, FLAT)  # one run without the larger val curve: the study's curves decide
    assert not check_bar("search factor 4", records, Budget(), None, "test").conditions["plateau"]


def test_the_table_lists_every_setting_with_records_and_the_failed_conditions(records: tuple) -> None:
    table = bar_table(Budget(), [None, "last_epoch"])
    assert "search factor 6" not in table  # no records of its rows
    assert "| +6.0 (3 seeds)" in table and "| yes" in table
    assert "no: +5 over >= 3 seeds" in table  # the held-out rows and the two-seed rule
    with pytest.raises(ConfigError, match="unknown rule 'window'"):
        bar_table(Budget(), ["window"])
    with pytest.raises(ConfigError, match="no records with budget 24 epochs"):
        bar_table(Budget(epochs=24))


def test_the_cli_fails_with_one_line_on_a_budget_without_records() -> None:
    proc = subprocess.run([sys.executable, "tracking/study_bar.py", "--epochs", "7"], cwd=REPO_ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "7 epochs" in proc.stderr
    proc = subprocess.run([sys.executable, "tracking/study_bar.py", "--min_seeds", "0"], cwd=REPO_ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "--min_seeds" in proc.stderr
