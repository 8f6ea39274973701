"""Paired bootstrap intervals: the statistic on hand-made differences, and the study's reading of its runs."""
from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_refused_in_one_line, write_fake_results, write_tiny_dataset
from lib.study.bootstrap import (best_of_two, best_of_two_table, bootstrap_table, paired_sequence_aucs,
                                 parse_attribute)
from lib.study.records import DECODING_RULES, RESULTS_DIR_VARIABLE, Budget, record_path
from lib.study.reproduce import results_folder, store_sequence_aucs
from lib.study.studies import get_study
from lib.test.analysis.bootstrap import paired_bootstrap
from lib.test.analysis.report import evaluate_trackers
from lib.test.evaluation.datasets import get_dataset
from lib.utils.errors import ConfigError, DataError


def paired_differences(*args, **kwargs) -> tuple[list[int], np.ndarray]:
    """The seeds and the (R, S) per-sequence differences, variant - reference, of ``paired_sequence_aucs``."""
    seeds, own, base = paired_sequence_aucs(*args, **kwargs)
    return seeds, own - base


def test_constant_differences_give_a_point_interval_and_the_threshold_share() -> None:
    result = paired_bootstrap(np.full((3, 20), 2.5), resamples=500, thresholds=(2.5, 3.0))
    assert result.mean == pytest.approx(2.5)
    assert result.sequences == pytest.approx((2.5, 2.5)) and result.seeds_and_sequences == pytest.approx((2.5, 2.5))
    assert result.share_at_least == {2.5: 1.0, 3.0: 0.0}
    assert (result.runs, result.num_sequences, result.resamples) == (3, 20, 500)


def test_seed_variation_shows_only_when_the_runs_are_resampled() -> None:
    # run 0 is 0 on every sequence, run 1 is 2: resampling sequences cannot move the mean of the two runs, while
    # resampling the runs draws run 0 twice in a quarter of the draws (mean 0) and run 1 twice in another quarter
    # (mean 2), so the 95 % interval reaches 0 and 2
    result = paired_bootstrap(np.array([[0.0] * 10, [2.0] * 10]), resamples=4000, rng_seed=3)
    assert result.mean == pytest.approx(1.0) and result.sequences == pytest.approx((1.0, 1.0))
    assert result.seeds_and_sequences == pytest.approx((0.0, 2.0))
    one_run = paired_bootstrap(np.array([[0.0, 2.0, 4.0]]), resamples=100)
    assert one_run.seeds_and_sequences is None and one_run.sequences[0] < one_run.sequences[1]


def test_the_sequence_interval_has_the_width_of_the_standard_error_and_is_deterministic() -> None:
    diffs = np.random.default_rng(0).normal(1.0, 4.0, size=(1, 400))
    result = paired_bootstrap(diffs, resamples=4000, rng_seed=1)
    low, high = result.sequences
    standard_error = diffs.std() / np.sqrt(diffs.size)
    assert low < diffs.mean() < high
    assert high - low == pytest.approx(2 * 1.96 * standard_error, rel=0.1)
    assert paired_bootstrap(diffs, resamples=4000, rng_seed=1) == result
    assert paired_bootstrap(diffs, resamples=4000, rng_seed=2).sequences != result.sequences


@pytest.mark.parametrize("diffs, resamples, level, message", [
    (np.zeros(5), 100, 0.95, "differences must be"), (np.zeros((2, 1)), 100, 0.95, "differences must be"),
    (np.array([[0.0, np.nan]]), 100, 0.95, "differences must be"),
    (np.zeros((1, 4)), 0, 0.95, "need resamples >= 1"), (np.zeros((1, 4)), 100, 1.0, "0 < level < 1")])
def test_bad_input_is_refused(diffs: np.ndarray, resamples: int, level: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        paired_bootstrap(diffs, resamples=resamples, level=level)


# ---------------------------------------------------------------- reading a study's runs
@pytest.fixture()
def study_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict:
    """Records of OSTrack and CMRTrack (main study, default budget) for seeds 0 and 1, the ``last_epoch`` rule
    scored for seed 0, and their result folders on a 3-sequence test split and a 4-sequence held-out set:
    OSTrack's boxes are exact, CMRTrack's shifted by 2 px (seed 0) and 4 px (seed 1), by 6 px for the rule, by
    twice as much on the held-out set, three times on the held-out set's invert-crossover copy (the same folder)."""
    monkeypatch.setenv(RESULTS_DIR_VARIABLE, str(tmp_path / "results"))
    root = write_tiny_dataset(tmp_path / "synth_ir", {"test": 3}, num_frames=10)
    holdout = write_tiny_dataset(tmp_path / "holdout", {"test": 4}, num_frames=10)
    sequences = get_dataset("synth_ir_test", root=root)
    held_out = get_dataset("synth_ir_test", root=holdout)
    baseline, full = get_study("main")
    out = tmp_path / "out"
    shifts = {("ostrack", 0): 0.0, ("ostrack", 1): 0.0, ("cmrtrack", 0): 2.0, ("cmrtrack", 1): 4.0}
    for (name, seed), shift in shifts.items():
        variant = baseline if name == "ostrack" else full
        record = {"variant": dataclasses.asdict(variant), "seed": seed, "budget": dataclasses.asdict(Budget()),
                  "chosen_epoch": 10, "val_auc": {"10": 50.0}}
        for split, seqs, split_shift in (("test", sequences, shift), ("holdout", held_out, 2 * shift),
                                         ("holdout_invert", held_out, 3 * shift)):
            folder = results_folder(variant, {**record, split: {}}, out, None, split)
            record[split] = {"auc": _auc(write_fake_results(folder, seqs, split_shift), seqs)}
        record["test"].update(p=0.0, p_norm=0.0, sa=0.0)
        if seed == 0:
            rule = DECODING_RULES["last_epoch"]
            record["rules"] = {rule.name: {"options": [], "epoch": 12, "test": {}}}
            folder = results_folder(variant, record, out, rule, "test")
            record["rules"][rule.name]["test"]["auc"] = _auc(
                write_fake_results(folder, sequences, 0.0 if name == "ostrack" else 6.0), sequences)
        path = record_path(variant, seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record))
    return {"root": root, "holdout": holdout, "out": out, "sequences": sequences, "baseline": baseline,
            "full": full}


def _auc(folder: Path, sequences: list) -> float:
    return 100.0 * evaluate_trackers(sequences, {"t": folder}).trackers["t"].overall.auc


def _per_sequence_auc(folder: Path, sequences: list) -> np.ndarray:
    report = evaluate_trackers(sequences, {"t": folder})
    return np.array([100.0 * report.trackers["t"].sequences[s.name].auc for s in sequences])


def test_paired_differences_are_the_per_sequence_auc_gaps_of_each_seed(study_runs: dict) -> None:
    env = study_runs
    seeds, diffs = paired_differences(env["full"], env["baseline"], Budget(), "test", None, env["out"], env["root"])
    assert seeds == [0, 1] and diffs.shape == (2, 3)
    for row, seed in zip(diffs, seeds):
        records = [json.loads(record_path(v, seed).read_text()) for v in (env["full"], env["baseline"])]
        own, base = (_per_sequence_auc(results_folder(v, r, env["out"], None, "test"), env["sequences"])
                     for v, r in zip((env["full"], env["baseline"]), records))
        np.testing.assert_allclose(row, own - base)
        assert row.mean() == pytest.approx(records[0]["test"]["auc"] - records[1]["test"]["auc"])
    assert np.all(diffs[1] < diffs[0]) and np.all(diffs < 0)  # 4 px off is worse than 2 px off
    rule = DECODING_RULES["last_epoch"]
    seeds, rule_diffs = paired_differences(env["full"], env["baseline"], Budget(), "test", rule, env["out"],
                                           env["root"], seeds=[0])
    assert seeds == [0] and np.all(rule_diffs < diffs[1])  # the rule's folders (6 px), not the default's
    seeds, held_out = paired_differences(env["full"], env["baseline"], Budget(), "holdout", None, env["out"],
                                         env["holdout"])
    assert seeds == [0, 1] and held_out.shape == (2, 4) and np.all(held_out.mean(axis=1) < diffs.mean(axis=1))
    seeds, inverted = paired_differences(env["full"], env["baseline"], Budget(), "holdout_invert", None, env["out"],
                                         env["holdout"])
    assert seeds == [0, 1] and np.all(inverted.mean(axis=1) < held_out.mean(axis=1))
    table = bootstrap_table(env["full"], env["baseline"], Budget(), [None],
                            {"test": env["root"], "holdout": env["holdout"], "holdout_invert": env["holdout"]},
                            env["out"], resamples=200)
    assert "| test split" in table and "| held-out set  " in table and "| 0,1 " in table
    assert "| held-out set, invert crossovers " in table
    assert f"{diffs.mean():+.1f}" in table and f"{held_out.mean():+.1f}" in table and f"{inverted.mean():+.1f}" in table
    one_seed = bootstrap_table(env["full"], env["baseline"], Budget(), [rule], {"test": env["root"]}, env["out"],
                               seeds=[0], resamples=200)
    assert "- (one seed)" in one_seed and f"{rule_diffs.mean():+.1f}" in one_seed
    default_only = bootstrap_table(env["full"], env["baseline"], Budget(), [None, rule],
                                   {"holdout_invert": env["holdout"]}, env["out"], seeds=[0], resamples=200)
    assert default_only.count("| held-out set, invert crossovers ") == 1 and rule.label not in default_only
    record = json.loads(record_path(env["full"], 0).read_text())
    with pytest.raises(ConfigError, match="invert crossovers: scored with the default decoding only, not with rule"):
        results_folder(env["full"], record, env["out"], rule, "holdout_invert")


def test_an_attribute_keeps_the_columns_of_the_sequences_with_or_without_its_flag(study_runs: dict) -> None:
    env = study_runs  # the tiny test split: seq_000 and seq_002 have OV, seq_001 has OC
    args = (env["full"], env["baseline"], Budget(), "test", None, env["out"], env["root"])
    _, every = paired_differences(*args)
    _, with_ov = paired_differences(*args, attribute=parse_attribute("OV"))
    _, without_ov = paired_differences(*args, attribute=parse_attribute("OV=0"))
    np.testing.assert_array_equal(with_ov, every[:, [0, 2]])
    np.testing.assert_array_equal(without_ov, every[:, [1]])
    table = bootstrap_table(*args[:3], [None], {"test": env["root"]}, env["out"], resamples=200,
                            attribute=("OV", True))
    assert "sequences with OV" in table and f"{every[:, [0, 2]].mean():+.1f}" in table
    seeds, own, base = paired_sequence_aucs(*args, attribute=("OV", True))
    np.testing.assert_allclose(own - base, with_ov)
    assert np.all(base > own) and f"| {base.mean():.1f} " in table and f"| {own.mean():.1f} " in table
    assert "AUC of ostrack" in table and "AUC of cmrtrack" in table
    with pytest.raises(ConfigError, match="no sequence of the test split has TC"):
        paired_differences(*args, attribute=("TC", True))
    with pytest.raises(ConfigError, match="--attribute: one sequence of the test split selected"):
        bootstrap_table(*args[:3], [None], {"test": env["root"]}, env["out"], resamples=200, attribute=("OV", False))
    assert parse_attribute("") is None and parse_attribute("DBC=1") == ("DBC", True)
    for bad in ("XX", "TC=2", "tc"):
        with pytest.raises(ConfigError, match="--attribute: .* must be FLAG or FLAG=0/1"):
            parse_attribute(bad)


def test_the_best_of_two_runs_keeps_the_better_run_of_each_sequence_paired_by_seed_or_shifted() -> None:
    first, second = np.array([[1.0, 5.0], [3.0, 0.0]]), np.array([[2.0, 2.0], [4.0, 4.0]])
    assert best_of_two(first, second, 0) == pytest.approx((2 + 5 + 4 + 4) / 4)
    assert best_of_two(first, second, 1) == pytest.approx((4 + 5 + 3 + 2) / 4)  # seed 0 with seed 1, 1 with 0
    assert best_of_two(first, first, 1) == pytest.approx((3 + 5 + 3 + 5) / 4)


def test_the_oracle_table_compares_the_pair_with_two_seeds_of_each_row(study_runs: dict) -> None:
    env = study_runs  # OSTrack exact for both seeds, CMRTrack 2 and 4 px off
    args = (env["full"], env["baseline"], Budget())
    table = best_of_two_table(*args, [None], {"test": env["root"], "holdout": env["holdout"]}, env["out"])
    for split, root, name in (("test", env["root"], "test split  "), ("holdout", env["holdout"], "held-out set")):
        _, own, base = paired_sequence_aucs(*args, split, None, env["out"], root)
        row = next(line for line in table.splitlines() if f"| {name}" in line)
        cells = [cell.strip() for cell in row.strip("|").split("|")]
        assert cells[2:] == ["0,1", str(own.shape[1]), f"{base.mean():.1f}", f"{own.mean():.1f}",
                             f"{best_of_two(own, base, 0):.1f}", f"{best_of_two(base, base, 1):.1f}",
                             f"{best_of_two(own, own, 1):.1f}"]
        assert best_of_two(own, base, 0) == pytest.approx(base.mean())  # the exact boxes win every sequence
        assert best_of_two(own, own, 1) > own.mean()
    assert "best of two seeds of ostrack" in table and table.startswith("Best of two runs per sequence: ")
    with pytest.raises(ConfigError, match="--oracle: cmrtrack and ostrack have runs of 1 common seed"):
        best_of_two_table(*args, [None], {"test": env["root"]}, env["out"], seeds=[0])
    with pytest.raises(ConfigError, match="nothing to compare"):
        best_of_two_table(*args, [None], {}, env["out"])


def test_a_folder_that_does_not_give_its_records_score_or_a_missing_seed_is_refused(study_runs: dict) -> None:
    env = study_runs
    args = (env["full"], env["baseline"], Budget(), "test")
    with pytest.raises(ConfigError, match="for seed 2"):
        paired_differences(*args, None, env["out"], env["root"], seeds=[0, 2])
    with pytest.raises(ConfigError, match="no holdout scores with rule 'last_epoch'"):
        paired_differences(env["full"], env["baseline"], Budget(), "holdout", DECODING_RULES["last_epoch"],
                           env["out"], env["holdout"], seeds=[0])
    with pytest.raises(DataError, match="ostrack__seed0.json says"):  # the held-out results, the test split's root
        paired_differences(env["full"], env["baseline"], Budget(), "holdout", None, env["out"], env["root"])
    with pytest.raises(ConfigError, match="rule 'last_epoch'"):
        paired_differences(*args, DECODING_RULES["last_epoch"], env["out"], env["root"], seeds=[1])
    with pytest.raises(ConfigError, match="compared with itself"):
        paired_differences(env["full"], env["full"], Budget(), "test", None, env["out"], env["root"])
    with pytest.raises(ConfigError, match="no seed with records of both"):
        paired_differences(get_study("ablation")[1], env["baseline"], Budget(), "test", None, env["out"], env["root"])
    with pytest.raises(ConfigError, match="nothing to compare"):
        bootstrap_table(env["full"], env["baseline"], Budget(), [], {"test": env["root"]}, env["out"])
    with pytest.raises(ValueError, match="resamples >= 1"):
        bootstrap_table(env["full"], env["baseline"], Budget(), [None], {"test": env["root"]}, env["out"],
                        resamples=0)
    folder = results_folder(env["full"], json.loads(record_path(env["full"], 0).read_text()), env["out"], None, "test")
    (folder / f"{env['sequences'][1].name}.txt").unlink()
    with pytest.raises(DataError, match=f"{env['sequences'][1].name}.txt: result file not found"):
        paired_differences(*args, None, env["out"], env["root"], seeds=[0])
    path = record_path(env["full"], 1)
    record = json.loads(path.read_text())
    record["test"]["auc"] += 0.5
    path.write_text(json.dumps(record))
    with pytest.raises(DataError, match="cmrtrack__seed1.json says"):
        paired_differences(*args, None, env["out"], env["root"], seeds=[1])


def test_per_sequence_aucs_stored_in_the_records_stand_in_for_the_result_files(study_runs: dict) -> None:
    env = study_runs
    roots = {"test": env["root"], "holdout": env["holdout"], "holdout_invert": env["holdout"]}
    splits = [("test", None, env["root"]), ("holdout", None, env["holdout"]), ("holdout_invert", None, env["holdout"]),
              ("test", DECODING_RULES["last_epoch"], env["root"])]
    from_folders = [paired_differences(env["full"], env["baseline"], Budget(), split, rule, env["out"], root,
                                       seeds=[0] if rule else ()) for split, rule, root in splits]
    for variant in (env["baseline"], env["full"]):  # seed 0 has the last_epoch rule's test split too
        assert [store_sequence_aucs(variant, seed, Budget(), env["out"], roots) for seed in (0, 1)] == [4, 3]
        assert [store_sequence_aucs(variant, seed, Budget(), env["out"], roots) for seed in (0, 1)] == [0, 0]
    record = json.loads(record_path(env["full"], 1).read_text())
    stored = record["holdout"]["sequence_auc"]
    assert list(stored) == [seq.name for seq in get_dataset("synth_ir_test", root=env["holdout"])]
    assert np.mean(list(stored.values())) == pytest.approx(record["holdout"]["auc"])
    shutil.rmtree(env["out"])
    for (split, rule, root), (seeds, diffs) in zip(splits, from_folders):
        again = paired_differences(env["full"], env["baseline"], Budget(), split, rule, env["out"], root,
                                   seeds=[0] if rule else ())
        assert again[0] == seeds
        np.testing.assert_allclose(again[1], diffs, atol=1e-9)
    assert store_sequence_aucs(env["full"], 1, Budget(), env["out"], roots) == 0
    del record["test"]["sequence_auc"]
    record_path(env["full"], 1).write_text(json.dumps(record))
    assert store_sequence_aucs(env["full"], 1, Budget(), env["out"], roots) == 0  # no result files: nothing to add
    with pytest.raises(DataError, match="synth_ir_test: results folder of cmrtrack not found"):
        paired_differences(env["full"], env["baseline"], Budget(), "test", None, env["out"], env["root"], seeds=[1])
    record["holdout"]["sequence_auc"] = {f"other_{name}": auc for name, auc in stored.items()}
    record_path(env["full"], 1).write_text(json.dumps(record))
    with pytest.raises(DataError, match="cmrtrack__seed1.json: its holdout AUCs are of 4 sequences that are not the 4"):
        paired_differences(env["full"], env["baseline"], Budget(), "holdout", None, env["out"], env["holdout"],
                           seeds=[1])


@pytest.mark.parametrize("options, message", [
    (["--variant", "cmrtrack", "--rules", "default,best"], "--rules: unknown rule 'best'"),
    (["--variant", "cmrtrack_sf6"], "--variant: 'cmrtrack_sf6' not in study 'main'"),
    (["--variant", "cmrtrack", "--seeds", "0,x"], "--seeds: expected comma-separated integers"),
    (["--variant", "cmrtrack", "--level", "95"], "--level in (0, 1)"),
    (["--variant", "cmrtrack", "--attribute", "XX"], "--attribute: 'XX' must be FLAG or FLAG=0/1"),
    (["--variant", "cmrtrack", "--holdout_invert", "no_such_folder"],
     "no synth_config.json, so not a benchmark with 'invert' crossovers")])
def test_the_command_refuses_bad_options_with_one_line(options: list[str], message: str) -> None:
    assert_refused_in_one_line("study_bootstrap.py", ["--study", "main", *options], message)
