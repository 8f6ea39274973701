"""Evaluation toolkit: hand-computed cases for every protocol rule, result reading, report, plots and the CLI."""
from __future__ import annotations

import json
import math
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import write_fake_results, write_json
from lib.test.analysis.attributes import attribute_groups, load_attributes
from lib.test.analysis.metrics import (NORM_PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS, box_iou, centre_error,
                                       score_sequence, state_accuracy)
from lib.test.analysis.report import evaluate_predictions, evaluate_trackers, summarize, write_report
from lib.test.analysis.results_io import Prediction, parse_results, parse_tracker, read_result_file
from lib.test.evaluation.datasets import Sequence, get_dataset
from lib.utils.antiuav_io import parse_labels
from lib.utils.errors import ConfigError, DataError

ROOT = Path(__file__).resolve().parents[1]


def labels_of(exist: list[int], rects: list[list[float]]):
    return parse_labels({"exist": exist, "gt_rect": rects}, "test")


def pred_of(entries: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    present = np.array([len(e) == 4 for e in entries])
    boxes = np.array([e if len(e) == 4 else [0.0] * 4 for e in entries], dtype=np.float64)
    return boxes, present


def seq_of(name: str, exist: list[int], rects: list[list[float]], attributes: dict | None = None) -> Sequence:
    return Sequence(name, "test", labels_of(exist, rects), attributes=attributes)


GT = [10.0, 10.0, 10.0, 10.0]


# ---------------------------------------------------------------- state accuracy
def test_sa_absent_frames_with_and_without_empty_prediction_and_skipped_frames():
    labels = labels_of([1, 0, 0, 1, 1, 0], [GT, [], [], GT, [], []])
    # frame 0: IoU 1; 1: absent + [] -> 1; 2: absent + box -> 0; 3: exists + [] -> 0; 4: exists, no gt -> skipped;
    # 5: absent + single value (the toolkit's len 1) -> 1
    entries = [GT, [], [5, 5, 5, 5], [], [1, 1, 1, 1], [0]]
    boxes, present = pred_of(entries)
    assert state_accuracy(boxes, present, labels) == pytest.approx((1 + 1 + 0 + 0 + 1) / 5)


def test_sa_iou_and_no_first_frame_replacement():
    labels = labels_of([1, 1], [GT, GT])
    boxes, present = pred_of([[15, 10, 10, 10], [10, 10, 10, 5]])  # IoU 50/150 and 50/100
    assert state_accuracy(boxes, present, labels) == pytest.approx((1 / 3 + 0.5) / 2)


def test_sa_all_zero_prediction_where_absent_is_not_empty():
    labels = labels_of([1, 0], [GT, []])
    boxes, present = pred_of([GT, [0, 0, 0, 0]])
    assert state_accuracy(boxes, present, labels) == pytest.approx(0.5)


# ---------------------------------------------------------------- success curve
def test_first_prediction_replaced_by_first_gt_in_curves():
    labels = labels_of([1, 1], [GT, GT])
    boxes, present = pred_of([[200, 200, 10, 10], [200, 200, 10, 10]])
    scores = score_sequence(boxes, present, labels)
    assert scores.success[0] == pytest.approx(0.5)  # frame 0 counts as IoU 1, frame 1 as 0
    assert scores.p == pytest.approx(0.5)
    assert scores.sa == 0.0  # SA scores the raw first prediction


def test_first_frame_absent_uses_zero_gt():
    labels = labels_of([0, 1], [[], GT])
    boxes, present = pred_of([GT, GT])
    scores = score_sequence(boxes, present, labels)
    assert scores.success[0] == pytest.approx(0.5)  # frame 0 becomes [0,0,0,0]: IoU -1, a miss
    assert scores.precision[0] == pytest.approx(1.0)  # error -1 is a hit
    assert scores.sa == pytest.approx(0.5)  # raw prediction GT where the target is absent -> 0


def test_success_threshold_is_strict():
    assert SUCCESS_THRESHOLDS[10] == 0.5 and SUCCESS_THRESHOLDS.size == 21
    labels = labels_of([1, 1], [GT, GT])
    boxes, present = pred_of([GT, [10, 10, 10, 5]])  # frame 1 IoU exactly 0.5
    scores = score_sequence(boxes, present, labels)
    assert box_iou(boxes[1:], labels.boxes[1:])[0] == 0.5
    assert scores.success[9] == 1.0 and scores.success[10] == 0.5
    assert scores.success[20] == 0.0  # nothing is > 1
    assert scores.auc == pytest.approx(np.mean(scores.success))


def test_minus_one_frames_in_both_curves():
    # frame 0 valid (replaced), 1 and 2 absent (gt zeros), 3 gt with x = 0 (not all-positive), 4 far off
    labels = labels_of([1, 0, 0, 1, 1], [GT, [], [], [0, 10, 10, 10], GT])
    boxes, present = pred_of([GT, [], GT, [0, 10, 10, 10], [110, 10, 10, 10]])
    scores = score_sequence(boxes, present, labels)
    # success: only frame 0 has IoU > 0; all 5 frames in the denominator
    assert scores.success[0] == pytest.approx(1 / 5)
    # precision: frame 0 (0 px) and the three -1 frames are hits, frame 4 (100 px) a miss
    assert scores.precision[0] == pytest.approx(4 / 5)
    assert scores.p == pytest.approx(4 / 5)
    assert scores.p_norm == pytest.approx(4 / 5)
    errors = centre_error(boxes, labels.boxes)
    assert errors[1] == errors[2] == errors[3] == -1.0


def test_empty_prediction_where_target_exists_is_zero_box():
    labels = labels_of([1, 1], [GT, [20, 20, 10, 10]])
    boxes, present = pred_of([GT, []])
    scores = score_sequence(boxes, present, labels)
    assert scores.success[0] == pytest.approx(0.5)
    # centre of [0,0,0,0] is (-0.5, -0.5); gt centre (24.5, 24.5): 25 * sqrt(2) px, beyond 20 px
    assert scores.p == pytest.approx(0.5)
    assert scores.precision[36] == pytest.approx(1.0) and scores.precision[35] == pytest.approx(0.5)


# ---------------------------------------------------------------- precision and normalised precision
def test_precision_threshold_inclusive_and_centre_convention():
    labels = labels_of([1, 1], [GT, GT])
    boxes, present = pred_of([GT, [30, 10, 10, 10]])  # 20 px to the right
    scores = score_sequence(boxes, present, labels)
    assert scores.precision[20] == 1.0 and scores.precision[19] == 0.5
    # a larger box with the same top-left corner: centres x + (w - 1) / 2 = 19.5 vs 14.5 -> (5, 5)
    err = centre_error(np.array([[10.0, 10, 20, 20]]), np.array([GT]))
    assert err[0] == pytest.approx(math.sqrt(50))


def test_normalised_precision():
    assert NORM_PRECISION_THRESHOLDS[20] == 0.2 and NORM_PRECISION_THRESHOLDS[-1] == 0.5
    labels = labels_of([1, 1, 1], [GT, GT, [10, 10, 0.5, 0.5]])
    boxes, present = pred_of([GT, [12, 10, 10, 10], [10.3, 10, 0.5, 0.5]])
    errors = centre_error(boxes, labels.boxes, normalized=True)
    assert errors[1] == 0.2  # 2 px / width 10
    assert errors[2] == pytest.approx(0.3)  # 0.3 px / max(0.5, 1)
    scores = score_sequence(boxes, present, labels)
    assert scores.norm_precision[20] == pytest.approx(2 / 3)
    assert scores.norm_precision[19] == pytest.approx(1 / 3)
    assert scores.norm_precision[29] == pytest.approx(2 / 3) and scores.norm_precision[31] == pytest.approx(1.0)


def test_perfect_tracker():
    labels = labels_of([1, 1, 1, 1], [GT, [12, 11, 8, 9], [15, 12, 10, 10], [20, 20, 5, 6]])
    scores = score_sequence(labels.boxes, np.ones(4, bool), labels)
    assert scores.auc == pytest.approx(20 / 21)  # the last threshold (IoU > 1) is never met
    assert scores.p == 1.0 and scores.p_norm == 1.0 and scores.sa == pytest.approx(1.0)
    with_absent = labels_of([1, 0, 1], [GT, [], GT])
    boxes, present = pred_of([GT, [], GT])
    scores = score_sequence(boxes, present, with_absent)
    assert scores.sa == 1.0 and scores.p == 1.0
    assert scores.auc == pytest.approx(2 / 3 * 20 / 21)  # the absent frame is a success-curve miss


def official_reference(entries: list[list[float]], exist: list[int], rects: list[list[float]]):
    """Frame-by-frame restatement of the official toolkit's rules, for comparison with the vectorised code."""
    sa = []
    for pred, gt, ex in zip(entries, rects, exist):
        if not ex:
            sa.append(1.0 if len(pred) in (0, 1) else 0.0)
        elif len(gt) == 4 and sum(gt) != 0:
            sa.append(scalar_iou(pred, gt) if len(pred) == 4 else 0.0)
    boxes = [list(p) if len(p) == 4 else [0.0] * 4 for p in entries]
    gts = [list(g) if len(g) == 4 else [0.0] * 4 for g in rects]
    boxes[0] = gts[0]
    ious, errs, norm_errs = [], [], []
    for b, g in zip(boxes, gts):
        valid = all(v > 0 for v in g)
        ious.append(scalar_iou(b, g) if valid else -1.0)
        cb = (b[0] + (b[2] - 1) / 2, b[1] + (b[3] - 1) / 2)
        cg = (g[0] + (g[2] - 1) / 2, g[1] + (g[3] - 1) / 2)
        errs.append(math.hypot(cb[0] - cg[0], cb[1] - cg[1]) if valid else -1.0)
        norm = math.hypot((cb[0] - cg[0]) / max(g[2], 1.0), (cb[1] - cg[1]) / max(g[3], 1.0))
        norm_errs.append(norm if valid else -1.0)
    succ = [sum(i > t for i in ious) / len(ious) for t in np.linspace(0, 1, 21)]
    prec = [sum(e <= t for e in errs) / len(errs) for t in range(51)]
    norm_prec = [sum(e <= t / 100 for e in norm_errs) / len(norm_errs) for t in range(51)]
    return float(np.mean(sa)), succ, prec, norm_prec


def scalar_iou(a: list[float], b: list[float]) -> float:
    ow = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    oh = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    if ow <= 0 or oh <= 0:
        return 0.0
    return ow * oh / (a[2] * a[3] + b[2] * b[3] - ow * oh)


def test_matches_frame_by_frame_reference_on_random_sequence():
    rng = np.random.default_rng(3)
    n = 300
    exist = (rng.random(n) > 0.2).astype(int).tolist()
    rects = [[float(v) for v in rng.uniform(1, 50, 2).tolist() + rng.uniform(2, 20, 2).tolist()] if e else []
             for e in exist]
    entries = [[] if rng.random() < 0.15 else (np.array(r) + rng.normal(0, 3, 4)).round(1).tolist() if r
               else rng.uniform(1, 40, 4).round(1).tolist() for r in rects]
    boxes, present = pred_of(entries)
    scores = score_sequence(boxes, present, labels_of(exist, rects))
    sa, succ, prec, norm_prec = official_reference(entries, exist, rects)
    assert scores.sa == pytest.approx(sa)
    np.testing.assert_allclose(scores.success, succ)
    np.testing.assert_allclose(scores.precision, prec)
    np.testing.assert_allclose(scores.norm_precision, norm_prec)
    assert 0.0 < scores.p_norm < 1.0 and 0.0 < scores.p < 1.0  # the thresholds at index 20 are in play


def test_state_accuracy_is_nan_when_every_frame_is_skipped():
    """Frames where the target exists but has no box are skipped; with nothing left SA is undefined, not 0."""
    assert math.isnan(score_sequence(*pred_of([[], []]), labels_of([1, 1], [[], []])).sa)


# ---------------------------------------------------------------- result files
def test_read_json_and_text_results(tmp_path):
    pred = read_result_file(write_json(tmp_path / "a.txt", [GT, [], [1, 2, 3, 4]]), num_frames=3)
    assert pred.present.tolist() == [True, False, True]
    assert pred.boxes[1].tolist() == [0, 0, 0, 0] and pred.times is None
    (tmp_path / "b.txt").write_text("10,10,10,10\n\n1 2\t3 4\n")
    (tmp_path / "b_time.txt").write_text("0.5\n0.25\n0.25\n")
    text = read_result_file(tmp_path / "b.txt", num_frames=3)
    assert text.present.tolist() == [True, False, True] and text.boxes[2].tolist() == [1, 2, 3, 4]
    assert text.fps == pytest.approx(3.0)
    (tmp_path / "c.txt").write_text("10,10,10,10\n0\n\n")  # a single number and a trailing empty line: absent
    (tmp_path / "times").mkdir()
    (tmp_path / "times" / "c_time.txt").write_text("0.5\n0.5\n0.5\n")  # the official toolkit's place
    trailing = read_result_file(tmp_path / "c.txt", num_frames=3)
    assert trailing.present.tolist() == [True, False, False] and trailing.fps == pytest.approx(2.0)


def test_xyxy_conversion(tmp_path):
    (tmp_path / "c.txt").write_text("10,10,19,24\n")
    pred = read_result_file(tmp_path / "c.txt", xyxy=True)
    assert pred.boxes[0].tolist() == [10, 10, 10, 15]  # w = x2 - x1 + 1, as the official toolkit's mode 2


@pytest.mark.parametrize("content, message", [
    (json.dumps({"res": [GT, GT]}), "holds 2 frames but the sequence has 3"),
    ('{"res": [[10, 10, 10, 10], [NaN, 1, 2, 3], []]}', "frame 1 holds a value that is not a finite number"),
    ("10,10,10,10\n1,2,inf,4\n\n", "frame 1 holds a value that is not a finite number"),
    (json.dumps({"res": [GT, [1, 2], []]}), "frame 1 must be [x, y, w, h] or empty"),
    ("10,10,10,10\nabc\n\n", "frame 1 holds a value that is not a finite number (NaN, infinity, text): ['abc']"),
    ("10,10,10,10\n\nnan\n", "frame 2 holds a value that is not a finite number"),
    (json.dumps({"res": [GT, [], [[1], [2], [3], [4]]]}), "frame 2 holds a value that is not a finite number"),
    (json.dumps({"res": [GT, ["x"], []]}), "frame 1 holds a value"),
    (json.dumps({"boxes": []}), "'res'"),
])
def test_bad_result_files_are_refused(tmp_path, content, message):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(DataError, match=str(path).replace("/", ".")) as err:
        read_result_file(path, num_frames=3)
    assert message in str(err.value)


def test_time_files_are_checked_against_the_result_file(tmp_path):
    path = write_json(tmp_path / "s.txt", [GT, GT])
    (tmp_path / "s_time.txt").write_text("0.1\n0.1\n0.1\n")
    with pytest.raises(DataError, match=r"s_time\.txt: holds 3 times but s\.txt has 2 frames"):
        read_result_file(path)
    (tmp_path / "s_time.txt").write_bytes(b"\xff\xfe0.1\n")
    with pytest.raises(DataError, match=r"s_time\.txt: not a text file"):
        read_result_file(path)


def test_missing_result_file(tmp_path):
    with pytest.raises(DataError, match="result file not found"):
        read_result_file(tmp_path / "none.txt")


def test_tracker_names():
    assert parse_tracker("ostrack:vitb_256", "antiuav410_test").path.parts[-3:] == ("ostrack", "vitb_256",
                                                                                   "antiuav410_test")
    assert parse_results("SiamDT=/x/y").path == Path("/x/y")
    for bad in ("ostrack", "../x:y"):
        with pytest.raises(ConfigError):
            parse_tracker(bad, "d")
    with pytest.raises(ConfigError):
        parse_results("nodir")


# ---------------------------------------------------------------- report
ATT_A = {"TC": True, "OV": False, "SV": False, "FM": False, "OC": False, "DBC": False, "TS": False, "SS": False,
         "MS": False, "NS": False}
ATT_B = {**ATT_A, "TC": False, "OV": True}


def three_sequences() -> list[Sequence]:
    return [seq_of("s1", [1, 1], [GT, GT], ATT_A), seq_of("s2", [1, 1], [GT, GT], ATT_B),
            seq_of("s3", [1, 1, 0], [GT, GT, []], ATT_A)]


def perfect(seq: Sequence) -> Prediction:
    return Prediction(seq.labels.boxes.copy(), seq.labels.exist.copy(), np.full(seq.num_frames, 0.1))


def lost(seq: Sequence) -> Prediction:
    boxes = np.tile([300.0, 300.0, 10.0, 10.0], (seq.num_frames, 1))
    return Prediction(boxes, np.ones(seq.num_frames, bool))


def test_attribute_filtering_and_deltas():
    seqs = three_sequences()
    preds = {"base": {s.name: lost(s) for s in seqs}, "good": {s.name: perfect(s) for s in seqs}}
    report = evaluate_predictions(seqs, preds, baseline="base", dataset="t")
    assert report.groups["TC"] == ["s1", "s3"] and report.groups["OV"] == ["s2"] and report.groups["FM"] == []
    good = report.trackers["good"]
    per_seq = good.sequences
    expected_tc = (per_seq["s1"].auc + per_seq["s3"].auc) / 2
    assert good.attributes["TC"].auc == pytest.approx(expected_tc)
    assert good.attributes["OV"].auc == pytest.approx(per_seq["s2"].auc)
    assert math.isnan(good.attributes["FM"].auc)
    assert good.overall.sa == pytest.approx(1.0)
    assert report.trackers["base"].overall.sa == 0.0  # boxes far away, and a box where the target is absent
    assert report.trackers["base"].sequences["s3"].success[0] == pytest.approx(1 / 3)
    delta = report.delta(good.overall)
    assert delta["auc"] == pytest.approx(good.overall.auc - report.trackers["base"].overall.auc)
    assert good.overall_fps == pytest.approx(10.0) and report.trackers["base"].overall_fps is None
    np.testing.assert_allclose(report.auc_differences("good"),
                               [per_seq[s].auc - report.trackers["base"].sequences[s].auc for s in ["s1", "s2", "s3"]])
    text = report.to_markdown()
    assert "### TC (Thermal Crossover), 2 sequences" in text and "| good" in text and "ΔAUC" in text
    data = report.to_json()
    assert data["trackers"]["good"]["attributes"]["FM"]["auc"] is None
    assert data["trackers"]["good"]["sequences"]["s2"]["sa"] == pytest.approx(1.0)
    json.dumps(data, allow_nan=False)


def test_summary_is_mean_of_sequence_curves():
    seqs = three_sequences()
    scores = [score_sequence(lost(s).boxes, lost(s).present, s.labels) for s in seqs]
    summary = summarize(scores)
    np.testing.assert_allclose(summary.success, np.mean([s.success for s in scores], axis=0))
    assert summary.auc == pytest.approx(np.mean([s.auc for s in scores]))


def test_summary_weighs_sequences_not_frames():
    """Overall scores are means of per-sequence scores (the toolkit's rule), so a long sequence counts once."""
    long_good = score_sequence(*pred_of([GT] * 9), labels_of([1] * 9, [GT] * 9))
    short_lost = score_sequence(*pred_of([GT, [300.0, 300.0, 10.0, 10.0]]), labels_of([1, 1], [GT, GT]))
    assert (long_good.sa, short_lost.sa) == (1.0, 0.5)
    summary = summarize([long_good, short_lost])
    assert summary.sa == pytest.approx(0.75)  # pooled over the 11 frames it would be 10 / 11
    np.testing.assert_allclose(summary.precision, (long_good.precision + short_lost.precision) / 2)
    np.testing.assert_allclose(summary.norm_precision, (long_good.norm_precision + short_lost.norm_precision) / 2)
    assert summary.p == pytest.approx(0.75) and summary.p_norm == pytest.approx(0.75)


def test_missing_prediction_refused_or_left_out():
    seqs = three_sequences()
    preds = {"a": {s.name: perfect(s) for s in seqs}, "b": {s.name: perfect(s) for s in seqs[:2]}}
    with pytest.raises(DataError, match="s3: no result for b"):
        evaluate_predictions(seqs, preds)
    report = evaluate_predictions(seqs, preds, allow_missing=True)
    assert report.sequence_names == ["s1", "s2"] and list(report.left_out) == ["s3"]
    with pytest.raises(ConfigError, match="--baseline"):
        evaluate_predictions(seqs, preds, baseline="c", allow_missing=True)


def test_attribute_folder(tmp_path):
    seqs = three_sequences()
    (tmp_path / "s1.txt").write_text("0,0,1,0,0,0,0,0,0,0")
    with pytest.raises(DataError, match="s2.txt"):
        load_attributes(seqs, tmp_path)
    for name in ("s2", "s3"):
        (tmp_path / f"{name}.txt").write_text("0,0,0,0,0,0,0,0,0,1")
    groups = attribute_groups(load_attributes(seqs, tmp_path))
    assert groups["SV"] == ["s1"] and groups["NS"] == ["s2", "s3"] and groups["TC"] == []


def test_write_report_plots(tmp_path):
    seqs = three_sequences()
    preds = {"base": {s.name: lost(s) for s in seqs}, "new:cfg": {s.name: perfect(s) for s in seqs}}
    report = evaluate_predictions(seqs, preds, baseline="base")
    with pytest.raises(ConfigError, match="--sequence"):
        write_report(report, tmp_path / "none", sequence="zz")
    assert not (tmp_path / "none").exists()
    written = write_report(report, tmp_path / "out", sequence="s3")
    names = {p.name for p in written}
    expected = {"performance.json", "report.md", "success.png", "precision.png", "norm_precision.png",
                "success_TC.png", "precision_OV.png", "radar_auc.png", "auc_diff_new_cfg.png", "center_error_s3.png"}
    assert expected <= names
    assert "success_FM.png" not in names  # no sequence carries FM
    for path in written:
        assert path.is_file() and path.stat().st_size > 0
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "out" / "performance.json").read_text())
    assert data["trackers"]["new:cfg"]["overall"]["sa"] == pytest.approx(1.0)


# ---------------------------------------------------------------- files and command line
def test_evaluate_trackers_on_tiny_dataset(tiny_antiuav, tmp_path):
    seqs = get_dataset("antiuav410_test", root=tiny_antiuav)
    a = write_fake_results(tmp_path / "a", seqs, 0.0)
    b = write_fake_results(tmp_path / "b", seqs, 3.0)
    report = evaluate_trackers(seqs, {"a": a, "b": b}, baseline="a")
    assert report.trackers["a"].overall.sa == pytest.approx(1.0)
    assert report.trackers["a"].overall_fps == pytest.approx(100.0)
    assert report.trackers["b"].overall.auc < report.trackers["a"].overall.auc
    assert report.groups["OV"] == ["seq_000"] and report.groups["OC"] == ["seq_001"]
    for seq in seqs:
        (b / f"{seq.name}.txt").write_text("abc\n")
    with pytest.raises(DataError, match=r"2 left out; the first: .*seq_000\.txt: frame 0 holds a value"):
        evaluate_trackers(seqs, {"a": a, "b": b}, baseline="a", allow_missing=True)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tracking" / "analysis_results.py"), *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def cli_args(tiny_antiuav: Path, tmp_path: Path, missing: str | None) -> list[str]:
    seqs = get_dataset("antiuav410_test", root=tiny_antiuav)
    a = write_fake_results(tmp_path / "a", seqs, 0.0)
    b = write_fake_results(tmp_path / "b", seqs, 3.0)
    if missing is not None:
        (b / f"{missing}.txt").unlink()
    return ["--dataset", "antiuav410_test", "--dataset_root", str(tiny_antiuav), "--results", f"A={a}", f"B={b}",
            "--baseline", "A", "--report_dir", str(tmp_path / "report")]


def test_cli_refuses_missing_result(tiny_antiuav, tmp_path, monkeypatch, capsys):
    args = cli_args(tiny_antiuav, tmp_path, missing="seq_001")
    monkeypatch.setattr(sys, "argv", ["analysis_results.py", *args])
    monkeypatch.syspath_prepend(str(ROOT / "tracking"))
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(ROOT / "tracking" / "analysis_results.py"), run_name="__main__")
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "seq_001.txt: result file not found" in err
    assert not (tmp_path / "report").exists()


def test_cli_allow_missing_writes_report(tiny_antiuav, tmp_path):
    done = run_cli(*cli_args(tiny_antiuav, tmp_path, missing="seq_001"), "--allow-missing", "--sequence", "seq_000")
    assert done.returncode == 0, done.stderr
    assert "left out seq_001" in done.stderr and "Left out: seq_001" in done.stdout
    assert "| A " in done.stdout and "ΔAUC" in done.stdout and "### OV (Out-of-View)" in done.stdout
    report = tmp_path / "report"
    data = json.loads((report / "performance.json").read_text())
    assert data["sequences"] == ["seq_000"] and data["trackers"]["A"]["overall"]["num_sequences"] == 1
    assert data["trackers"]["A"]["overall"]["sa"] == pytest.approx(1.0)
    for name in ("success.png", "success_OV.png", "radar_auc.png", "center_error_seq_000.png", "auc_diff_B.png"):
        assert (report / name).stat().st_size > 0
