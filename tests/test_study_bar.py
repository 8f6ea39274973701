"""The study's bar, checked from run records: paired gaps, the plateau rule, each condition, and the CLI."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from lib.registry import REPO_ROOT
from lib.study.bar import BarCheck, Plateau, bar_table, budget_table, check_bar, paired_gap, plateau_gain
from lib.study.cli import parse_budget
from lib.study.records import DECODING_RULES, RESULTS_DIR_VARIABLE, Budget, parse_rules, record_path
from lib.study.studies import BAR_ROWS, Variant
from lib.study.tables import PairedGap, signed_points
from lib.utils.errors import ConfigError

FLAT = {"2": 40.0, "4": 60.0, "6": 64.0, "8": 65.0, "10": 64.5, "12": 64.8}  # last third (10, 12) <= 65.0
RISING = {"2": 40.0, "4": 50.0, "6": 55.0, "8": 58.0, "10": 60.0, "12": 63.0}  # 63 - 58 = +5
ROWS = BAR_ROWS["search factor 4"]
LAST = DECODING_RULES["last_epoch"]


def test_plateau_gain_compares_the_last_third_with_everything_before() -> None:
    assert plateau_gain(FLAT) == pytest.approx(-0.2)
    assert plateau_gain(RISING) == pytest.approx(5.0)
    assert plateau_gain({"12": 3.0, "2": 1.0, "4": 2.0}) == pytest.approx(1.0)  # sorted by epoch, not by key text
    with pytest.raises(ConfigError, match="two evaluations"):
        plateau_gain({"12": 50.0})


def test_paired_gap_uses_only_common_seeds() -> None:
    gap = paired_gap({0: 70.0, 1: 72.0, 5: 99.0}, {0: 60.0, 1: 66.0, 2: 10.0})
    assert gap.seeds == (0, 1) and gap.mean == pytest.approx(8.0) and str(gap) == "+8.0 (2 seeds)"
    assert gap.at_least(8.0, 2) and not gap.at_least(8.0, 3) and not gap.above(8.0)
    assert str(paired_gap({3: 1.0}, {3: 0.5})) == "+0.5 (1 seed)"
    assert paired_gap({0: 1.0}, {1: 1.0}).mean is None and not paired_gap({0: 1.0}, {1: 1.0}).above(-10.0)


def test_a_gap_that_rounds_onto_its_threshold_shows_which_side_it_is_on() -> None:
    short = paired_gap({0: 74.996, 1: 75.0, 2: 74.992}, {0: 70.0, 1: 70.0, 2: 70.0})
    assert str(short) == "+5.0 (3 seeds)" and not short.at_least(5.0, 3)
    assert short.text(5.0) == "+4.996 (3 seeds)" and short.text(0.0) == "+5.0 (3 seeds)"
    assert paired_gap({0: 70.04}, {0: 70.0}).text(0.0) == "+0.04 (1 seed)"
    assert paired_gap({0: 75.0}, {0: 70.0}).text(5.0) == "+5.0 (1 seed)"  # on the margin exactly: it is met
    assert paired_gap({0: 70.0}, {0: 70.3}).text(0.0) == "-0.3 (1 seed)"
    assert paired_gap({0: 1.0}, {1: 1.0}).text(5.0) == "- (no common seed)"


def test_a_mean_on_its_threshold_up_to_float_rounding_counts_as_on_it() -> None:
    on_margin = PairedGap((0, 1, 2), 4.999999999999997)  # e.g. three differences of tenths summed in float
    assert on_margin.at_least(5.0, 3) and on_margin.text(5.0) == "+5.0 (3 seeds)"
    assert not PairedGap((0,), 4.99999999).at_least(5.0, 1)
    assert not PairedGap((0,), 3e-12).above(0.0) and PairedGap((0,), 1e-8).above(0.0)
    assert signed_points(4.9999999, 5.0) == "+4.9999999" and signed_points(-0.04, 0.0) == "-0.04"
    plateau = Plateau({0: 1.0000000000000036, 1: -2.0}, {}, tolerance=1.0)
    assert plateau.holds and not Plateau({0: 1.04}, {}, tolerance=1.0).holds


def _write(variant: Variant, seed: int, test: float, holdout: float, val_auc: dict[str, float],
           rules: dict | None = None, budget: Budget = Budget()) -> None:
    record = {"variant": dataclasses.asdict(variant), "seed": seed, "budget": dataclasses.asdict(budget),
              "chosen_epoch": 12, "val_auc": val_auc, "test": {"auc": test, "p": test, "p_norm": test, "sa": test},
              "holdout": {"auc": holdout}}
    if rules:
        record["rules"] = rules
    path = record_path(variant, seed, budget)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))


@pytest.fixture()
def records(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Factor-4 rows, three seeds: baseline 60 + seed test / 50 held-out, no_counterfactual +2 / +1, CMRTrack
    +6 / +3; the baseline's val curves flat; ``last_epoch`` scored for seeds 0 and 1 only, CMRTrack 7 ahead."""
    monkeypatch.setenv(RESULTS_DIR_VARIABLE, str(tmp_path / "results"))
    baseline, ablation, full = ROWS
    for seed in range(3):
        for variant, gain, held_out, rule_gain in ((baseline, 0.0, 0.0, 0.0), (ablation, 2.0, 1.0, 1.0),
                                                   (full, 6.0, 3.0, 7.0)):
            rules = None if seed == 2 else {"last_epoch": {"epoch": 12, "test": {"auc": 60.0 + rule_gain}}}
            _write(variant, seed, 60.0 + gain + seed, 50.0 + held_out, FLAT, rules)
    return tmp_path / "results"


def _check(split: str = "test", rule=None, **options) -> BarCheck:
    checks = check_bar("search factor 4", ROWS, Budget(), (rule,), **options)
    return next(check for check in checks if check.split == split)


def _failed(check: BarCheck) -> list[str]:
    return [name for name, holds in check.conditions.items() if not holds]


def test_the_bar_holds_for_a_large_enough_gain_and_each_condition_can_fail(records: Path) -> None:
    baseline, ablation, full = ROWS
    check = _check()
    assert check.full_vs_baseline.mean == pytest.approx(6.0) and check.full_vs_baseline.seeds == (0, 1, 2)
    assert check.full_vs_ablation.mean == pytest.approx(4.0) and check.ablation_vs_baseline.mean == pytest.approx(2.0)
    assert check.met and _failed(check) == []
    assert _failed(_check("holdout")) == ["+5 over >= 3 seeds"]  # +3 there
    assert _check(margin=6.0).met and _failed(_check(margin=6.5)) == ["+5 over >= 3 seeds".replace("5", "6.5")]
    assert _failed(_check(min_seeds=4)) == ["+5 over >= 4 seeds"]
    # a rule scored for two seeds only: +7 on those two, enough for the margin but not for three seeds
    rule = _check(rule=LAST)
    assert rule.full_vs_baseline.seeds == (0, 1) and rule.full_vs_baseline.mean == pytest.approx(7.0)
    assert _failed(rule) == ["+5 over >= 3 seeds"] and _check(rule=LAST, min_seeds=2).met
    _write(ablation, 0, 59.0, 50.0, FLAT)  # the ablation below the baseline for one seed: mean +1.0, still above
    assert _check().ablation_vs_baseline.mean == pytest.approx(1.0) and _check().met
    for seed in range(3):
        _write(ablation, seed, 70.0, 50.0, FLAT)  # the ablation above the full model
    assert _failed(_check()) == ["above w/o cf"]
    for seed in range(3):
        _write(ablation, seed, 55.0, 50.0, FLAT)  # the ablation below the baseline
    assert _failed(_check()) == ["both above the baseline"]


def test_the_plateau_is_the_baselines_over_all_its_seeds(records: Path) -> None:
    baseline = ROWS[0]
    _write(baseline, 7, 60.0, 50.0, RISING)  # a seed the other rows lack, still rising: the plateau fails
    check = _check()
    assert check.full_vs_baseline.seeds == (0, 1, 2) and check.plateau.gains[7] == pytest.approx(5.0)
    assert _failed(check) == ["plateau"] and _failed(_check("holdout", min_seeds=1, margin=2.0)) == ["plateau"]
    for seed in (0, 1, 2, 7):  # every baseline run tracked on the larger val benchmark, flat there: it decides
        _write(baseline, seed, 60.0 + seed, 50.0, RISING, {"large_val": {"large_val_auc": FLAT, "epoch": 8}})
    check = _check()
    assert check.plateau.curve == "larger val benchmark" and check.plateau.deciding[0] == pytest.approx(-0.2)
    assert check.met
    _write(baseline, 2, 62.0, 50.0, RISING)  # one run without the larger val curve: its study's curve decides it
    assert _check().plateau.curve == "larger val benchmark where tracked" and _failed(_check()) == ["plateau"]
    for seed in (0, 1, 7):  # the study's curves flat, the larger ones rising: those decide, not the study's
        _write(baseline, seed, 60.0 + seed, 50.0, FLAT, {"large_val": {"large_val_auc": RISING, "epoch": 8}})
    _write(baseline, 2, 62.0, 50.0, FLAT)
    assert _failed(_check()) == ["plateau"] and _check().plateau.deciding[2] == pytest.approx(-0.2)
    _write(baseline, 2, 62.0, 50.0, RISING, {"large_val": {"large_val_auc": FLAT, "epoch": 8,
                                                             "large_val": {"root": "val8", "sequences": 8}}})
    _write(baseline, 0, 60.0, 50.0, RISING, {"large_val": {"large_val_auc": FLAT, "epoch": 8,
                                                             "large_val": {"root": "val40", "sequences": 40}}})
    with pytest.raises(ConfigError, match=r"one benchmark, got seed 0: val40 \(40 sequences\), seed 2: val8"):
        _check()
    record_path(baseline, 7).unlink()
    record_path(baseline, 0).unlink()
    _write(baseline, 1, 61.0, 50.0, {"12": 60.0})
    with pytest.raises(ConfigError, match=r"ostrack__seed1\.json: a val curve needs two"):
        _check()


def test_without_baseline_records_the_plateau_and_the_baseline_conditions_fail(records: Path) -> None:
    for seed in range(3):
        record_path(ROWS[0], seed).unlink()
    check = _check()
    assert check.full_vs_baseline.mean is None and check.full_vs_ablation.mean == pytest.approx(4.0)
    assert _failed(check) == ["+5 over >= 3 seeds", "both above the baseline", "plateau"]
    plateau_table = bar_table(Budget()).split("\n\n")[0]
    assert "| search factor 4 | -" in plateau_table and "| no (study's val split)" in plateau_table


def test_the_table_lists_every_setting_with_records_and_the_failed_conditions(records: Path) -> None:
    plateau_table, table = bar_table(Budget(), [None, LAST]).split("\n\n")
    assert "| search factor 4 | 0,1,2 " in plateau_table and "| yes (study's val split)" in plateau_table
    assert "search factor 6" not in plateau_table + table  # no records of its rows
    lines = table.splitlines()[2:]
    assert len(lines) == 3  # the default on both splits, the rule on the test split (not scored on the other)
    assert "| +6.0 (3 seeds) " in lines[0] and lines[0].rstrip(" |").endswith("yes")
    assert lines[1].rstrip(" |").endswith("no: +5 over >= 3 seeds")  # held-out, +3
    assert "| +7.0 (2 seeds) " in lines[2] and lines[2].rstrip(" |").endswith("no: +5 over >= 3 seeds")
    _write(ROWS[2], 0, 62.988, 50.0, FLAT)  # full - baseline +4.996 on the test split: shown so, and not met
    line = bar_table(Budget()).split("\n\n")[1].splitlines()[2]
    assert "| +4.996 (3 seeds) " in line and line.rstrip(" |").endswith("no: +5 over >= 3 seeds")
    with pytest.raises(ConfigError, match="'window_on_appearance' applies to cmrtrack only"):
        bar_table(Budget(), parse_rules("window_on_appearance"))
    with pytest.raises(ConfigError, match="give at least one rule"):
        bar_table(Budget(), [])
    with pytest.raises(ConfigError, match="no records with budget 24 epochs"):
        bar_table(Budget(epochs=24))
    _write(ROWS[0], 0, 60.0, 50.0, {**FLAT, "12": 66.04})  # a gain of +1.04: shown with the digits that fail it
    plateau_table, _, note = bar_table(Budget(), [None, DECODING_RULES["no_window"]]).split("\n\n")
    assert "| +1.04, -0.2, -0.2 " in plateau_table and "| no (study's val split)" in plateau_table
    assert note == "Not scored at this budget for two rows of any setting: no_window."


def test_the_budget_table_pairs_each_budget_with_the_one_before(records: Path) -> None:
    baseline, ablation, _ = ROWS
    longer = Budget(epochs=24)
    for seed in (0, 1, 3):  # seed 3 only at 24 epochs: in the mean, not in the paired gain
        curve = {"large_val_auc": {"24": 70.0 + seed}}
        last = {"test": {"auc": 64.0 + seed}, "holdout": {"auc": 55.0}}
        _write(baseline, seed, 0.0, 0.0, FLAT, {"large_val": curve, "last_epoch": last}, longer)
    lines = budget_table([baseline, ablation], [Budget(), longer, Budget(epochs=36)]).splitlines()[2:]
    assert len(lines) == 3  # the baseline at 12 and 24 epochs, the ablation at 12; nothing at 36
    cells = [cell.strip() for cell in lines[1].strip("|").split("|")]
    assert cells[1:3] == ["24 x 2048", "0,1,3"]
    assert cells[3:5] == ["71.3 (3 seeds)", "- (no common seed)"]  # no larger val curve at 12 epochs
    assert cells[5:7] == ["65.3 (3 seeds)", "+4.5 (2 seeds)"]  # last_epoch at 12: 60 (seeds 0, 1); 64 and 65
    assert cells[7:] == ["55.0 (3 seeds)", "- (no common seed)"]  # held-out not scored with last_epoch at 12
    assert [cell.strip() for cell in lines[0].strip("|").split("|")][3:7] == ["-", "-", "60.0 (2 seeds)", "-"]
    with pytest.raises(ConfigError, match="at least two budgets"):
        budget_table([baseline], [Budget()])
    with pytest.raises(ConfigError, match="no variant of the bar has a record"):
        budget_table([baseline], [Budget(epochs=36), Budget(epochs=48)])


def test_parse_budget_reads_the_record_suffix_and_refuses_other_text() -> None:
    assert parse_budget("24x2048v2") == Budget(24, 2048, 2)
    for text in ("24x2048", "24x2048v2x", "ax2048v2", "0x2048v2"):
        with pytest.raises(ConfigError, match=f"budget '{text}'"):
            parse_budget(text)


def test_parse_rules_maps_names_and_refuses_unknown_ones() -> None:
    assert parse_rules("default, last_epoch,,") == [None, LAST]
    with pytest.raises(ConfigError, match="unknown rule 'best'"):
        parse_rules("best")
    with pytest.raises(ConfigError, match="unknown rule 'default'"):
        parse_rules("default", allow_default=False)
    with pytest.raises(ConfigError,
                       match="--rules: last_epoch given more than once in 'last_epoch,default,last_epoch'"):
        parse_rules("last_epoch,default,last_epoch")


def test_the_cli_fails_with_one_line_on_bad_options() -> None:
    for options, message in ((["--epochs", "7"], "7 epochs"), (["--min_seeds", "0"], "--min_seeds"),
                             (["--rules", "default,best"], "unknown rule 'best'"),
                             (["--budgets", "24x2048v2,36x"], "budget '36x'"),
                             (["--budgets", "24x2048v2,24x2048v2"], "more than once"),
                             (["--eval_every", "0"], "eval_every must each be >= 1")):
        proc = subprocess.run([sys.executable, "tracking/study_bar.py", *options], cwd=REPO_ROOT,
                              capture_output=True, text=True)
        assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and message in proc.stderr
