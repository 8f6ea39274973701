"""Failure conditions: which frames a motion cue could help in, on hand-made sequences and on a study's runs."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_refused_in_one_line, write_fake_results
from lib.study.failures import benchmark_conditions, row_condition_counts, tracked_search_factor
from lib.study.records import RESULTS_DIR_VARIABLE, Budget, record_path
from lib.study.reproduce import results_folder
from lib.study.studies import get_study
from lib.synthetic import FrameRange, generate_dataset, simulate_sequence
from lib.test.analysis.failures import (CONDITIONS, FrameConditions, classify_frames, conditions_table,
                                        count_conditions, losses, search_windows, simulate_benchmark_sequence)
from lib.test.evaluation.datasets import get_dataset
from lib.utils.errors import ConfigError, DataError

BOX = [100.0, 100.0, 20.0, 20.0]  # centre (110, 110), s = 20


def _conditions(n: int, **changes: np.ndarray) -> FrameConditions:
    """A target of 20 x 20 px at BOX in all ``n`` frames, contrast 40, moving 3 px a frame, with ``changes``."""
    base = {"exist": np.ones(n, bool), "boxes": np.tile(BOX, (n, 1)), "contrast": np.full(n, 40.0),
            "displacement": np.full(n, 3.0)}
    base.update(changes)
    return FrameConditions(**base)


def test_each_frame_gets_the_first_condition_that_holds() -> None:
    exist = np.array([1, 1, 0, 1, 1, 1, 1, 1, 1, 1], bool)
    contrast = np.array([40, 40, 40, 40, 40, -5, 40, 40, -5, -20], float)
    displacement = np.array([0, 3, 3, 3, 3, 3, 25, 0.5, 0.5, 25])
    cond = _conditions(10, exist=exist, contrast=contrast, displacement=displacement)
    pred = np.tile(BOX, (10, 1))
    pred[3] = [400.0, 100.0, 20.0, 20.0]  # frame 4 is searched around (410, 110): 60 px a side, target outside
    labels = classify_frames(cond, pred, factor=3.0)
    names = [CONDITIONS[k] if k >= 0 else None for k in labels]
    assert names == [None, "moving", None, "reappeared", "outside", "faint", "fast", "still", "faint", "inverted"]
    assert classify_frames(cond, pred, factor=40.0)[4] == CONDITIONS.index("moving")  # a 800 px window holds it
    assert classify_frames(cond, pred, 3.0, still_px=0.1)[7] == CONDITIONS.index("moving")
    assert classify_frames(cond, pred, 3.0, fast_px=30.0)[6] == CONDITIONS.index("moving")


def test_the_search_window_is_centred_on_the_previous_box_with_the_trackers_side() -> None:
    pred = np.array([[10.0, 20.0, 8.0, 2.0], [50.0, 60.0, 9.0, 4.0], [0.0, 0.0, 1.0, 1.0]])
    windows = search_windows(pred, factor=4.0)
    assert np.all(np.isnan(windows[0]))
    np.testing.assert_allclose(windows[1:], [[14.0, 21.0, 16.0, 16.0], [54.5, 62.0, 24.0, 24.0]])


def test_a_loss_starts_a_long_enough_run_of_failed_frames_and_absences_do_not_end_it() -> None:
    failed = np.array([0, 1, 1, 0, 1, 1, 0, 1, 1, 1, 0, 1, 1], bool)
    exist = np.array([1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1], bool)
    onsets, lengths = losses(failed, exist, min_run=3)  # 4-5 and 7-9 are one run; 11-12 reaches the end
    np.testing.assert_array_equal(onsets, [4, 11])
    np.testing.assert_array_equal(lengths, [5, 2])
    onsets, lengths = losses(failed, exist, min_run=2)
    np.testing.assert_array_equal(onsets, [1, 4, 11])
    np.testing.assert_array_equal(lengths, [2, 5, 2])
    onsets, lengths = losses(np.ones(4, bool), np.ones(4, bool), min_run=1)  # frame 0 is never failed
    np.testing.assert_array_equal(onsets, [1])
    np.testing.assert_array_equal(lengths, [3])
    assert all(a.size == 0 for a in losses(np.zeros(5, bool), np.ones(5, bool)))


def test_counts_split_the_failed_frames_and_onsets_by_condition() -> None:
    n = 12
    contrast = np.full(n, 40.0)
    contrast[4:6] = 2.0  # a crossover in frames 4 and 5, where the tracker loses the target
    cond = _conditions(n, contrast=contrast)
    pred = np.tile(BOX, (n, 1))
    pred[4:] = [300.0, 300.0, 20.0, 20.0]
    pred[2] = [95.0, 95.0, 30.0, 30.0]  # centred on BOX, IoU 400 / 900: centred but failed
    counts = count_conditions(cond, pred, factor=4.0, min_run=3)
    # frames 1-3 tracked, 4 lost in the crossover, 5-11 searched around the wrong box (outside before faint)
    expected_frames = {"moving": 3, "faint": 1, "outside": 7}
    for k, name in enumerate(CONDITIONS):
        assert counts.frames[k] == expected_frames.get(name, 0)
        assert counts.failed[k] == (1 if name == "moving" else expected_frames.get(name, 0))
        assert counts.centred[k] == (3 if name == "moving" else 0)
        assert counts.onsets[k] == (1 if name == "faint" else 0)
        assert counts.loss_frames[k] == (8 if name == "faint" else 0)
    table = conditions_table({"t": counts}, {"t": 1})
    assert "| t | faint | 9.1 | 100.0 | 11.1 | 0.0 | 1.0 | 8.0 |" in table
    assert "| t | moving | 27.3 | 33.3 | 11.1 | 100.0 | 0.0 | - |" in table
    assert "| t | all | 100.0 | 81.8 | 100.0 | 27.3 | 1.0 | 8.0 |" in table
    assert "| t | still | 0.0 | - | 0.0 | - | 0.0 | - |" in table
    with pytest.raises(DataError, match="11 tracked boxes for a sequence of 12 frames"):
        count_conditions(cond, pred[:-1], factor=4.0)


def test_the_simulation_is_checked_against_the_labels_on_disk(synth_pair: Path, tmp_path: Path) -> None:
    conditions = benchmark_conditions(synth_pair)
    assert sorted(conditions) == ["synth_test_0000", "synth_test_0001"]
    labels = json.loads((synth_pair / "test" / "synth_test_0001" / "IR_label.json").read_text())
    cond = conditions["synth_test_0001"]
    np.testing.assert_array_equal(cond.exist, np.array(labels["exist"], bool))
    assert cond.displacement[0] == 0.0 and np.all(cond.displacement[1:] > 0.0)
    with pytest.raises(DataError, match="not a synthetic sequence name"):
        simulate_benchmark_sequence(synth_pair, "uav_0001")
    with pytest.raises(DataError, match="not a synthetic benchmark config"):
        simulate_benchmark_sequence(tmp_path, "synth_test_0000")
    copy = tmp_path / "copy"
    (copy / "test" / "synth_test_0000").mkdir(parents=True)
    (copy / "synth_config.json").write_text((synth_pair / "synth_config.json").read_text())
    labels = json.loads((synth_pair / "test" / "synth_test_0000" / "IR_label.json").read_text())
    labels["gt_rect"][3][0] += 1.0
    (copy / "test" / "synth_test_0000" / "IR_label.json").write_text(json.dumps(labels))
    with pytest.raises(DataError, match="IR_label.json: labels differ from the simulation of synth_test_0000"):
        simulate_benchmark_sequence(copy, "synth_test_0000")


def test_the_simulation_follows_the_crossover_model_of_the_config(tmp_path: Path) -> None:
    root = tmp_path / "invert"
    generate_dataset(root, 5, [("test", 3)], FrameRange(14, 14), progress=False, crossover="invert")
    fade = simulate_sequence(5, "test", 2, FrameRange(14, 14))
    assert fade.plan.tc
    contrast = simulate_benchmark_sequence(root, "synth_test_0002").target.contrast
    inverted = simulate_sequence(5, "test", 2, FrameRange(14, 14), "invert")
    np.testing.assert_array_equal(contrast, inverted.target.contrast)
    assert not np.array_equal(contrast, fade.target.contrast)
    config = json.loads((root / "synth_config.json").read_text())
    (root / "synth_config.json").write_text(json.dumps({**config, "crossover": "melt"}))
    with pytest.raises(DataError, match="synth_config.json: crossover model must be one of fade, invert, got 'melt'"):
        simulate_benchmark_sequence(root, "synth_test_0002")


def test_a_rows_counts_sum_over_its_recorded_runs(synth_pair: Path, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(RESULTS_DIR_VARIABLE, str(tmp_path / "results"))
    variant = get_study("search_factor")[0]
    assert tracked_search_factor(variant) == 6.0 and tracked_search_factor(get_study("main")[0]) == 4.0
    sequences = get_dataset("synth_ir_test", root=synth_pair)
    out = tmp_path / "out"
    for seed, shift in ((0, 0.0), (1, 400.0)):  # exact boxes, and boxes far to the right
        record = {"variant": dataclasses.asdict(variant), "seed": seed, "budget": dataclasses.asdict(Budget()),
                  "chosen_epoch": 12, "val_auc": {"12": 40.0},
                  "test": {"auc": 40.0, "p": 50.0, "p_norm": 45.0, "sa": 41.0}}
        write_fake_results(results_folder(variant, record, out, None, "test"), sequences, shift)
        record_path(variant, seed).parent.mkdir(parents=True, exist_ok=True)
        record_path(variant, seed).write_text(json.dumps(record))
    conditions = benchmark_conditions(synth_pair)
    scored_frames = sum(int(c.exist[1:].sum()) for c in conditions.values())
    seeds, exact = row_condition_counts(variant, Budget(), None, "test", conditions, synth_pair, out, seeds=[0])
    assert seeds == [0] and exact.frames.sum() == scored_frames and exact.failed.sum() == 0
    assert exact.onsets.sum() == 0 and exact.loss_frames.sum() == 0
    seeds, both = row_condition_counts(variant, Budget(), None, "test", conditions, synth_pair, out, min_run=3)
    assert seeds == [0, 1] and both.frames.sum() == 2 * scored_frames
    assert both.failed.sum() == scored_frames and both.onsets.sum() == len(conditions)
    assert both.loss_frames.sum() == scored_frames  # seed 1 loses each sequence at frame 1 for good
    with pytest.raises(ConfigError, match="ostrack_sf6: no record with budget 12x2048v2 for seed 2"):
        row_condition_counts(variant, Budget(), None, "test", conditions, synth_pair, out, seeds=[0, 2])
    record = json.loads(record_path(variant, 0).read_text())
    record["holdout"] = {**record["test"], "root": "another_benchmark"}
    record_path(variant, 0).write_text(json.dumps(record))
    with pytest.raises(ConfigError, match=f"its held-out .* scored on another_benchmark, not on {synth_pair.name}"):
        row_condition_counts(variant, Budget(), None, "holdout", conditions, synth_pair, out, seeds=[0])


@pytest.mark.parametrize("options, message", [
    (["--variants", "ostrack_sf6,cmrtrack"], "--variants: cmrtrack not in study 'search_factor'"),
    (["--variants", "ostrack_sf6", "--split", "holdout"], "--split holdout: needs --holdout DIR"),
    (["--variants", "ostrack_sf6", "--split", "holdout_invert", "--holdout", "no_such_folder"],
     "no synth_config.json, so not a benchmark with 'invert' crossovers"),
    (["--variants", "ostrack_sf6", "--still_px", "30"], "0 <= --still_px < --fast_px")])
def test_the_command_refuses_bad_options_with_one_line(options: list[str], message: str) -> None:
    assert_refused_in_one_line("failure_analysis.py", ["--study", "search_factor", *options], message)
