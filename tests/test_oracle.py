"""The perfect-motion diagnosis: which frames get the ground truth's Gaussian, where it lies, a study row's table."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import assert_refused_in_one_line, write_fake_results
from lib.registry import get_script
from lib.study import oracle as study_oracle
from lib.study.failures import benchmark_conditions
from lib.study.oracle import ORACLE_RUN_IDS, oracle_conditions, oracle_folder, oracle_table, shown_frames
from lib.study.records import RESULTS_DIR_VARIABLE, Budget, record_path
from lib.study.reproduce import results_folder, score_results, study_run
from lib.study.studies import get_study
from lib.test.analysis.failures import FrameConditions
from lib.test.analysis.oracle import OracleMotionTracker, crop_heatmap, visible_frames
from lib.test.evaluation.datasets import get_dataset
from lib.test.evaluation.tracker import track_sequence
from lib.utils.crop import CropWindow, window_around
from lib.utils.errors import ConfigError, DataError
from lib.utils.heatmap import generate_heatmap

CMR = get_script("cmrtrack")


def test_visible_frames_need_the_target_now_and_before_with_contrast_and_motion() -> None:
    cond = FrameConditions(exist=np.array([1, 1, 1, 0, 1, 1, 1, 1], bool), boxes=np.zeros((8, 4)),
                           contrast=np.array([40, 40, 40, 0, 40, 40, -5, -30.0]),
                           displacement=np.array([0, 3, 0.5, 0, 3, 3, 3, 3.0]))
    np.testing.assert_array_equal(visible_frames(cond), [0, 1, 0, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(shown_frames(cond, "visible"), visible_frames(cond))
    np.testing.assert_array_equal(shown_frames(cond, "oracle"), cond.exist)
    with pytest.raises(ConfigError, match="motion mode must be one of oracle, visible, got 'model'"):
        shown_frames(cond, "model")


def test_the_crop_heatmap_is_the_training_label_of_the_box_in_the_crop() -> None:
    window = CropWindow(x0=100.0, y0=50.0, side=64.0, out_size=128)
    box = np.array([124.0, 70.0, 8.0, 8.0])  # crop xywh (48, 40, 16, 16): centre (56, 48) px = cells (7, 6)
    heatmap = crop_heatmap(box, window, 16)
    assert heatmap.shape == (1, 1, 16, 16) and float(heatmap[0, 0, 6, 7]) == 1.0
    torch.testing.assert_close(heatmap[0], generate_heatmap(torch.tensor([[0.375, 0.3125, 0.125, 0.125]]), 16))
    edge = np.array([150.0, 60.0, 32.0, 32.0])  # centre 2 px right of the crop: the label of a negative, all zero
    assert float(generate_heatmap(torch.tensor([[0.78125, 0.15625, 0.5, 0.5]]), 16).max()) > 0.4  # its tail
    assert float(crop_heatmap(edge, window, 16).abs().max()) == 0.0


def _tracker_with_spy():
    torch.manual_seed(0)
    params = CMR.parameters_fn()("vit_tiny_synth", [], checkpoint="unused.pth.tar", device="cpu")
    network = CMR.build_model(params.cfg, training=False)
    calls: list[dict] = []
    network.register_forward_pre_hook(lambda module, args, kwargs: calls.append(dict(kwargs)), with_kwargs=True)
    return OracleMotionTracker(params, network=network), params, calls


def test_the_tracker_hands_the_network_the_label_gaussian_in_shown_frames_only(tiny_antiuav: Path) -> None:
    tracker, params, calls = _tracker_with_spy()
    seq = get_dataset("synth_ir_test", root=tiny_antiuav)[0]
    with pytest.raises(DataError, match="set_sequence was not called before this sequence"):
        track_sequence(tracker, seq)
    exist, labelled = seq.labels.exist.copy(), seq.labels.labelled.copy()
    exist[0] = labelled[0] = False  # the tracker starts at frame 1
    late = dataclasses.replace(seq, labels=dataclasses.replace(seq.labels, exist=exist, labelled=labelled))
    shown = np.zeros(seq.num_frames, bool)
    shown[[2, 5]] = True
    tracker.set_sequence(late, shown)
    result = track_sequence(tracker, late)
    assert len(calls) == seq.num_frames - 2 and all(set(c) == {"diff", "motion"} for c in calls)
    for frame in range(2, seq.num_frames):
        motion = calls[frame - 2]["motion"]
        if not shown[frame]:
            assert float(motion.abs().max()) == 0.0
            continue
        window = window_around(result.boxes[frame - 1], params.search_factor, params.search_size)
        expected = crop_heatmap(seq.labels.boxes[frame], window, 16)
        assert float(expected.max()) == 1.0
        torch.testing.assert_close(motion, expected)
    with pytest.raises(DataError, match="set_sequence was not called before this sequence"):
        track_sequence(tracker, seq)  # no stale labels of the previous sequence
    with pytest.raises(DataError, match=f"{seq.name}: 3 motion frames for {seq.num_frames} frames"):
        tracker.set_sequence(seq, np.ones(3, bool))
    with pytest.raises(ValueError, match=r"a given motion map must be \(1, 1, 16, 16\), got \(1, 1, 8, 8\)"):
        tracker.network(tracker.template, torch.zeros(1, 3, 128, 128), diff=torch.zeros(1, 1, 128, 128),
                        motion=torch.zeros(1, 1, 8, 8))


def test_a_rows_table_tracks_each_mode_once_beside_the_records_own_auc(synth_pair: Path, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(RESULTS_DIR_VARIABLE, str(tmp_path / "results"))
    variant = next(v for v in get_study("search_factor") if v.name == "cmrtrack_fbn_cg_sf6")
    out, budget = tmp_path / "out", Budget()
    run = study_run(variant, 0, budget, out)
    torch.manual_seed(0)
    network = CMR.build_model(run.cfg(), training=False)
    run.checkpoint(12).parent.mkdir(parents=True)
    torch.save({"net": network.state_dict()}, run.checkpoint(12))
    record = {"variant": dataclasses.asdict(variant), "seed": 0, "budget": dataclasses.asdict(budget),
              "chosen_epoch": 12, "val_auc": {"12": 40.0}, "test": {"auc": 41.5, "p": 52.0, "p_norm": 48.0, "sa": 42.0}}
    record_path(variant, 0).parent.mkdir(parents=True)
    record_path(variant, 0).write_text(json.dumps(record))
    table = oracle_table(variant, budget, [0], "test", synth_pair, out, ["oracle", "visible"])
    lines = table.splitlines()
    assert [cell.strip() for cell in lines[0].split("|")[1:-1]] == [
        "seed", "chosen epoch", "own M_t AUC", "own M_t P", "oracle AUC", "oracle P", "visible AUC", "visible P"]
    cells = [cell.strip() for cell in lines[2].split("|")[1:-1]]
    assert cells[:4] == ["0", "12", "41.5", "52.0"] and len(lines) == 4
    sequences = get_dataset("synth_ir_test", root=synth_pair)
    for mode, cell, run_id in (("oracle", 4, 2002), ("visible", 6, 2000)):
        folder = oracle_folder(variant, record, mode, "test", out)
        assert folder == run.save_dir / "test" / "tracking_results" / "cmrtrack" / f"vit_tiny_synth_{run_id}" / \
            "synth_ir_test"
        assert sorted(p.name for p in folder.glob("*.txt")) == [
            "synth_test_0000.txt", "synth_test_0000_time.txt", "synth_test_0001.txt", "synth_test_0001_time.txt"]
        scores = score_results(sequences, folder, mode)
        assert cells[cell] == f"{scores['auc']:.1f} ({scores['auc'] - 41.5:+.1f})"
        assert cells[cell + 1] == f"{scores['p']:.1f} ({scores['p'] - 52.0:+.1f})"
    assert [cell.strip() for cell in lines[3].split("|")[1:-1]][:4] == ["mean", "", "41.5", "52.0"]
    assert oracle_folder(variant, record, "oracle", "holdout", out).parent.name == "vit_tiny_synth_2003"
    assert len(set(ORACLE_RUN_IDS.values())) == 4
    with monkeypatch.context() as patch:
        patch.setattr(study_oracle, "track_sequence", lambda *args: pytest.fail("tracked again"))
        assert oracle_table(variant, budget, [0], "test", synth_pair, out, ["oracle", "visible"]) == table
    write_fake_results(results_folder(variant, record, out, None, "test"), sequences, 0.0)
    write_fake_results(oracle_folder(variant, record, "visible", "test", out), sequences, 400.0)
    conditions = benchmark_conditions(synth_pair)
    counts = oracle_conditions(variant, budget, [0], "test", conditions, out, ["visible"])
    frames = sum(int(cond.exist[1:].sum()) for cond in conditions.values())
    assert list(counts) == ["own M_t", "visible"]
    assert counts["own M_t"].centred.sum() == frames and counts["own M_t"].failed.sum() == 0
    assert counts["visible"].centred.sum() == 0 and counts["visible"].failed.sum() == frames
    with pytest.raises(ConfigError, match="cmrtrack_fbn_cg_sf6: no record with budget 12x2048v2 for seed 1"):
        oracle_table(variant, budget, [0, 1], "test", synth_pair, out, ["oracle"])
    with pytest.raises(ConfigError, match="no held-out set scores"):
        oracle_table(variant, budget, [0], "holdout", synth_pair, out, ["oracle"])
    record_path(variant, 0).write_text(json.dumps({**record, "holdout": {"auc": 40.0, "root": "synth_ir_holdout"}}))
    with pytest.raises(ConfigError, match=f"seed0.json: its held-out set was scored on synth_ir_holdout, not on "
                                          f"{synth_pair.name} as given now"):
        oracle_table(variant, budget, [0], "holdout", synth_pair, out, ["oracle"])
    with pytest.raises(ConfigError, match="split must be one of test, holdout, got 'holdout_invert'"):
        oracle_table(variant, budget, [0], "holdout_invert", synth_pair, out, ["oracle"])
    with pytest.raises(ConfigError, match="motion modes must be some of oracle, visible, got model"):
        oracle_table(variant, budget, [0], "test", synth_pair, out, ["model"])


@pytest.mark.parametrize("options, message", [
    (["--variant", "ostrack_sf6"], "--variant: 'ostrack_sf6' is not a cmrtrack row of study 'search_factor'"),
    (["--variant", "cmrtrack_fbn_cg_sf6", "--split", "holdout"], "--split holdout: needs --holdout DIR")])
def test_the_command_refuses_bad_options_with_one_line(options: list[str], message: str) -> None:
    assert_refused_in_one_line("motion_oracle.py", ["--study", "search_factor", *options], message)
