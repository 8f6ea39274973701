"""The test-time tracker, the dataset runner and ``tracking/test.py``.

Behaviour of the tracking procedure (crop <-> image mapping, absent rule, late initialisation) is checked with a
small fake network that scores the brightness of the search crop, so that it really follows the warm square of
the tiny dataset. The runner and the command use the real ``vit_tiny_synth`` model with random weights saved as a
checkpoint.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from conftest import write_tiny_sequence
from lib.models.layers.head import CenterPredictor
from lib.registry import REPO_ROOT, get_script
from lib.test.analysis.results_io import read_result_file
from lib.test.evaluation.datasets import get_dataset
from lib.test.evaluation.running import run_dataset, worker_device
from lib.test.evaluation.tracker import Tracker, track_sequence
from lib.test.parameter import build_parameters
from lib.test.parameter.ostrack import parameters
from lib.test.tracker.basetracker import clip_box
from lib.test.tracker.data_utils import Preprocessor
from lib.test.tracker.ostrack import OSTrackTracker
from lib.test.utils.hann import hann1d, hann2d
from lib.utils.errors import CheckpointError, ConfigError, DataError
from lib.utils.io import atomic_torch_save

CONFIG = "vit_tiny_synth"  # template 64, search 128 at factor 4, stride 8 -> 16 x 16 score map
BOX_W, BOX_H = 12.0, 10.0  # the tiny dataset's target size


class _Head:
    cal_bbox = staticmethod(CenterPredictor.cal_bbox)


class BrightnessNet(nn.Module):
    """Fake tracker network: the score of a cell is a sigmoid of the mean brightness of a target-sized (31 x 31
    pixel) search patch centred on the cell, so it peaks at the cell nearest the target's centre.

    Size is fixed to the tiny target's (12 x 10 image pixels in the 44-pixel window around a 12 x 10 state) and the
    offset to the cell centre, so a correct crop/decode/map-back chain follows the square to within a cell.
    """

    def __init__(self) -> None:
        super().__init__()
        self.box_head = _Head()

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> dict[str, torch.Tensor]:
        patches = F.avg_pool2d(search.float().mean(dim=1, keepdim=True), kernel_size=31, stride=1, padding=15)
        cells = patches[..., 4::8, 4::8]
        side = np.ceil(np.sqrt(BOX_W * BOX_H) * 4.0)
        size = torch.tensor([BOX_W / side, BOX_H / side]).view(1, 2, 1, 1).expand(1, 2, *cells.shape[-2:])
        return {"score_map": torch.sigmoid(3.0 * cells).to(search.dtype), "size_map": size.to(search.dtype),
                "offset_map": torch.full_like(size, 0.5).to(search.dtype)}


def iou(a: list[float], b: list[float]) -> float:
    ax2, ay2, bx2, by2 = a[0] + a[2], a[1] + a[3], b[0] + b[2], b[1] + b[3]
    inter = max(0.0, min(ax2, bx2) - max(a[0], b[0])) * max(0.0, min(ay2, by2) - max(a[1], b[1]))
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def fake_tracker(options: list[str] | None = None, precision: str = "fp32") -> OSTrackTracker:
    params = parameters(CONFIG, cfg_options=options, checkpoint="unused.pth.tar", device="cpu", precision=precision)
    return OSTrackTracker(params, network=BrightnessNet())


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random ``vit_tiny_synth`` weights in the trainer's checkpoint layout (key ``net``)."""
    torch.manual_seed(0)
    net = get_script("ostrack").build_model(get_script("ostrack").load_config(CONFIG), training=False)
    path = tmp_path_factory.mktemp("ckpt") / "OSTrack_ep0010.pth.tar"
    atomic_torch_save(path, {"net": net.state_dict(), "epoch": 10})
    return path


def real_tracker_def(checkpoint: Path, save_dir: Path, precision: str = "fp32") -> Tracker:
    params = parameters(CONFIG, checkpoint=checkpoint, device="cpu", precision=precision)
    return Tracker(params, "antiuav410_test", save_dir=save_dir)


def read_results(folder: Path, seq: str) -> tuple[list, list[str]]:
    res = json.loads((folder / f"{seq}.txt").read_text())["res"]
    return res, (folder / f"{seq}_time.txt").read_text().split()


# ---------------------------------------------------------------- helpers

def test_hann_window_is_positive_symmetric_and_centred() -> None:
    window = hann1d(16)
    assert torch.all(window > 0) and torch.allclose(window, window.flip(0))
    assert int(hann1d(17).argmax()) == 8 and float(hann1d(17).max()) == pytest.approx(1.0)
    grid = hann2d(16, 12)
    assert grid.shape == (1, 1, 16, 12)
    assert torch.allclose(grid[0, 0], window.view(16, 1) * hann1d(12).view(1, 12))


def test_preprocessor_converts_bgr_to_normalised_rgb() -> None:
    crop = np.zeros((2, 2, 3), np.uint8)
    crop[..., 0], crop[..., 2] = 255, 0  # pure blue in BGR
    out = Preprocessor([0.5, 0.5, 0.5], [0.25, 0.25, 0.25]).process(crop)
    assert out.shape == (1, 3, 2, 2) and out.dtype == torch.float32
    assert torch.allclose(out[0, 0], torch.full((2, 2), -2.0)) and torch.allclose(out[0, 2], torch.full((2, 2), 2.0))
    assert Preprocessor([0.5] * 3, [0.25] * 3, dtype=torch.bfloat16).process(crop).dtype == torch.bfloat16


def test_clip_box_keeps_margin_inside_image() -> None:
    assert clip_box([10, 10, 20, 20], 100, 100, margin=10) == [10, 10, 20, 20]
    assert clip_box([-5, 95, 20, 20], 100, 100, margin=10) == [0, 90, 15, 10]
    assert clip_box([200, 200, 5, 5], 100, 100, margin=10) == [90, 90, 10, 10]


def test_parameters_default_checkpoint_and_precision_checks(tmp_path: Path) -> None:
    params = build_parameters("ostrack", CONFIG, ["TEST.EPOCH=7", "TEST.SEARCH_FACTOR=5"], device="cpu",
                              save_dir=tmp_path)
    assert params.checkpoint == tmp_path / "checkpoints/train/ostrack/vit_tiny_synth/OSTrack_ep0007.pth.tar"
    assert (params.search_factor, params.search_size, params.template_size) == (5.0, 128, 64)
    with pytest.raises(ConfigError, match="fp16"):
        parameters(CONFIG, device="cpu", precision="fp16")
    with pytest.raises(ConfigError, match="TEST.NOPE"):
        parameters(CONFIG, cfg_options=["TEST.NOPE=1"], device="cpu")
    with pytest.raises(ConfigError, match="TEST.SEARCH_SIZE is 144 but DATA.SEARCH.SIZE, the size the network is "
                                          "built for, is 128"):
        parameters(CONFIG, cfg_options=["TEST.SEARCH_SIZE=144"], device="cpu")


def test_worker_device_spreads_cuda_only() -> None:
    assert [worker_device("cuda", k, 2) for k in range(3)] == ["cuda:0", "cuda:1", "cuda:0"]
    assert worker_device("cpu", 3, 2) == "cpu" and worker_device("cuda", 3, 1) == "cuda"


# ---------------------------------------------------------------- tracking procedure (fake network)

def test_tracker_follows_the_target(tiny_antiuav: Path) -> None:
    seq = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_000"])[0]
    result = track_sequence(fake_tracker(), seq)
    assert len(result) == seq.num_frames == len(result.times)
    assert result.boxes[0] == seq.labels.boxes[0].tolist()
    overlaps = [iou(box, gt.tolist()) for box, gt in zip(result.boxes[1:], seq.labels.boxes[1:])]
    assert min(overlaps) > 0.5, overlaps


class TruthNet(nn.Module):
    """Fake network that outputs the true box exactly: a one-hot score at the cell holding the true centre, with
    that cell's offset and size maps set to it. ``target`` is the box in the search crop as normalised ``cxcywh``."""

    def __init__(self, cells: int) -> None:
        super().__init__()
        self.box_head = _Head()
        self.cells = cells
        self.target = (0.5, 0.5, 0.1, 0.1)

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> dict[str, torch.Tensor]:
        n = self.cells
        cx, cy, w, h = self.target
        col, row = int(cx * n), int(cy * n)
        score, size, offset = torch.zeros(1, 1, n, n), torch.zeros(1, 2, n, n), torch.zeros(1, 2, n, n)
        score[0, 0, row, col] = 1.0
        size[0, :, row, col] = torch.tensor([w, h])
        offset[0, :, row, col] = torch.tensor([cx * n - col, cy * n - row])
        return {"score_map": score, "size_map": size, "offset_map": offset}


class TruthTracker(OSTrackTracker):
    """Feeds :class:`TruthNet` the ground truth of the frame being tracked, mapped into the search crop."""

    truth: list[float]

    def run_network(self, search: torch.Tensor, crop: np.ndarray, window) -> dict[str, torch.Tensor]:
        x, y, w, h = window.box_to_crop(np.array(self.truth)) / window.out_size
        self.network.target = (x + 0.5 * w, y + 0.5 * h, w, h)
        return super().run_network(search, crop, window)


def test_crop_decode_and_map_back_reproduce_the_true_box_exactly(tiny_antiuav: Path) -> None:
    """A half-pixel error anywhere in cropping, decoding or mapping back would show here (the brightness test
    above only checks IoU > 0.5)."""
    params = parameters(CONFIG, checkpoint="unused.pth.tar", device="cpu")
    tracker = TruthTracker(params, network=TruthNet(params.search_size // params.cfg.MODEL.BACKBONE.STRIDE))
    seq = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_000"])[0]
    frames = list(seq.iter_frames())
    tracker.initialize(frames[0], {"init_bbox": seq.labels.boxes[0].tolist()})
    for frame, truth in zip(frames[1:], seq.labels.boxes[1:]):
        tracker.truth = truth.tolist()
        np.testing.assert_allclose(tracker.track(frame)["target_bbox"], truth, atol=1e-4)


def test_older_anti_uav_video_layout_is_read_and_tracked(tiny_antiuav: Path, tmp_path: Path) -> None:
    """``antiuav_test``: ``<seq>/infrared.mp4`` + ``infrared.json`` with the same keys; a video shorter than its
    labels fails with one line naming the file."""
    source = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_000"])[0]
    seq_dir = tmp_path / "test" / "clip"
    seq_dir.mkdir(parents=True)
    frames = list(source.iter_frames())
    writer = cv2.VideoWriter(str(seq_dir / "infrared.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25,
                             (frames[0].shape[1], frames[0].shape[0]))
    for frame in frames:
        writer.write(frame)
    writer.release()
    labels = json.loads((tiny_antiuav / "test" / "seq_000" / "IR_label.json").read_text())
    (seq_dir / "infrared.json").write_text(json.dumps(labels))
    seq = get_dataset("antiuav_test", root=tmp_path)[0]
    assert seq.name == "clip" and seq.num_frames == len(frames)
    result = track_sequence(fake_tracker(), seq)
    assert min(iou(b, g.tolist()) for b, g in zip(result.boxes[1:], seq.labels.boxes[1:])) > 0.5
    (seq_dir / "infrared.json").write_text(json.dumps({k: v + v[-1:] for k, v in labels.items()}))
    with pytest.raises(DataError, match="infrared.mp4: video ends at frame 12, labels cover 13"):
        track_sequence(fake_tracker(), get_dataset("antiuav_test", root=tmp_path)[0])


def test_tracker_fails_to_follow_with_a_wrong_window_mapping(tiny_antiuav: Path, monkeypatch) -> None:
    """The previous test can fail: decoding in the wrong frame of reference loses the target."""
    seq = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_000"])[0]
    tracker = fake_tracker()
    monkeypatch.setattr(tracker, "decode", lambda out, window: (np.array([0.0, 0.0, BOX_W, BOX_H]), 1.0))
    result = track_sequence(tracker, seq)
    assert max(iou(b, g.tolist()) for b, g in zip(result.boxes[1:], seq.labels.boxes[1:])) < 0.5


def test_absent_threshold_outputs_empty_and_keeps_state(tiny_antiuav: Path) -> None:
    seq = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_001"])[0]  # absent at frame 5
    result = track_sequence(fake_tracker(["TEST.ABSENT_THRESHOLD=0.5"]), seq)
    assert [i for i, box in enumerate(result.boxes) if box == []] == [5]
    assert iou(result.boxes[6], seq.labels.boxes[6].tolist()) > 0.5
    without = track_sequence(fake_tracker(), seq)
    assert all(len(box) == 4 for box in without.boxes)


def test_first_frames_absent_initialise_at_first_labelled_frame(tmp_path: Path) -> None:
    write_tiny_sequence(tmp_path / "test" / "late", 8, seed=3, absent=(0, 1))
    seq = get_dataset("antiuav410_test", root=tmp_path)[0]
    result = track_sequence(fake_tracker(), seq)
    assert result.boxes[:2] == [[], []] and result.times[:2] == [0.0, 0.0]
    assert result.boxes[2] == seq.labels.boxes[2].tolist()
    assert all(iou(b, g.tolist()) > 0.5 for b, g in zip(result.boxes[3:], seq.labels.boxes[3:]))


def test_sequence_without_labelled_frame_fails(tmp_path: Path) -> None:
    write_tiny_sequence(tmp_path / "test" / "empty", 3, absent=(0, 1, 2))
    with pytest.raises(DataError, match="no frame with a labelled target"):
        track_sequence(fake_tracker(), get_dataset("antiuav410_test", root=tmp_path)[0])


def test_bf16_casts_network_inputs_and_tracks(tiny_antiuav: Path, checkpoint: Path) -> None:
    tracker = real_tracker_def(checkpoint, Path("unused"), precision="bf16").create_tracker()
    assert all(p.dtype == torch.bfloat16 for p in tracker.network.parameters())
    seq = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_000"])[0]
    result = track_sequence(tracker, seq)
    assert tracker.template.dtype == torch.bfloat16
    assert len(result) == seq.num_frames and all(np.isfinite(box).all() and len(box) == 4 for box in result.boxes)
    fake = track_sequence(fake_tracker(precision="bf16"), seq)
    assert min(iou(b, g.tolist()) for b, g in zip(fake.boxes[1:], seq.labels.boxes[1:])) > 0.5


# ---------------------------------------------------------------- runner and result files

def test_checkpoint_of_another_architecture_is_refused(checkpoint: Path, tmp_path: Path) -> None:
    params = parameters(CONFIG, cfg_options=["MODEL.BACKBONE.DEPTH=2"], checkpoint=checkpoint, device="cpu")
    with pytest.raises(CheckpointError, match=r"OSTrack_ep0010\.pth\.tar: the encoder does not match.*block tensors "
                                              r"the model lacks.*another depth"):
        Tracker(params, "antiuav410_test", save_dir=tmp_path).create_tracker()


def test_sequence_names_cannot_leave_the_results_folder(checkpoint: Path, tmp_path: Path) -> None:
    tracker_def = real_tracker_def(checkpoint, tmp_path)
    for bad in ("../evil", "a/b", ".."):
        with pytest.raises(DataError, match="invalid sequence name"):
            tracker_def.result_paths(bad)
    assert not (tmp_path / "test" / "tracking_results" / "ostrack" / CONFIG / "evil.txt").exists()
    swept = Tracker(tracker_def.params, "antiuav410_test", save_dir=tmp_path, run_id=3)
    assert swept.results_dir == tmp_path.resolve() / "test/tracking_results/ostrack/vit_tiny_synth_003/antiuav410_test"


def test_results_are_never_half_written(tiny_antiuav: Path, checkpoint: Path, tmp_path: Path, monkeypatch) -> None:
    tracker_def = real_tracker_def(checkpoint, tmp_path)
    seq = get_dataset("antiuav410_test", root=tiny_antiuav, sequences=["seq_000"])[0]

    def crash(*_args, **_kwargs) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("lib.utils.io.os.replace", crash)
    with pytest.raises(OSError, match="disk full"):
        tracker_def.run_sequence(tracker_def.create_tracker(), seq)
    assert list(tracker_def.results_dir.iterdir()) == []
    assert not tracker_def.is_complete(seq)


def test_corrupt_frame_fails_only_its_sequence(tmp_path: Path, checkpoint: Path) -> None:
    for k in range(2):
        write_tiny_sequence(tmp_path / "data" / "test" / f"seq_{k}", 6, seed=k)
    (tmp_path / "data" / "test" / "seq_1" / "000004.jpg").write_bytes(b"\xff\xd8 not a jpeg")
    tracker_def = real_tracker_def(checkpoint, tmp_path / "out")
    summary = run_dataset(get_dataset("antiuav410_test", root=tmp_path / "data"), tracker_def)
    assert summary.completed == ["seq_0"] and list(summary.failed) == ["seq_1"]
    assert "000004.jpg" in summary.failed["seq_1"] and "\n" not in summary.failed["seq_1"]
    assert sorted(p.name for p in tracker_def.results_dir.iterdir()) == ["seq_0.txt", "seq_0_time.txt"]


def test_parallel_workers_match_sequential_run(tiny_antiuav: Path, checkpoint: Path, tmp_path: Path) -> None:
    sequences = get_dataset("antiuav410_test", root=tiny_antiuav)
    serial = real_tracker_def(checkpoint, tmp_path / "serial")
    parallel = real_tracker_def(checkpoint, tmp_path / "parallel")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as in the workers, so that both runs do the same arithmetic
    try:
        assert run_dataset(sequences, serial, threads=0).completed == ["seq_000", "seq_001"]
    finally:
        torch.set_num_threads(threads)
    summary = run_dataset(sequences, parallel, threads=2)
    assert sorted(summary.completed) == ["seq_000", "seq_001"] and not summary.failed
    for seq in sequences:
        assert read_results(serial.results_dir, seq.name)[0] == read_results(parallel.results_dir, seq.name)[0]


# ---------------------------------------------------------------- the command

def run_test_py(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    return subprocess.run([sys.executable, str(REPO_ROOT / "tracking" / "test.py"), "ostrack", CONFIG, *args],
                          capture_output=True, text=True, env=env, timeout=120, cwd=REPO_ROOT)


def test_command_writes_results_selects_and_resumes(tiny_antiuav: Path, checkpoint: Path, tmp_path: Path) -> None:
    common = ["--dataset", "antiuav410_test", "--dataset_root", str(tiny_antiuav), "--checkpoint", str(checkpoint),
              "--save_dir", str(tmp_path), "--device", "cpu"]
    folder = tmp_path / "test" / "tracking_results" / "ostrack" / CONFIG / "antiuav410_test"
    first = run_test_py(*common, "--sequence", "seq_000")
    assert first.returncode == 0, first.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["seq_000.txt", "seq_000_time.txt"]
    res, times = read_results(folder, "seq_000")
    assert len(res) == len(times) == 12
    assert all(len(box) == 4 and all(isinstance(v, float) for v in box) for box in res)
    assert all(round(v, 2) == v for box in res for v in box)
    stamp = (folder / "seq_000.txt").stat().st_mtime_ns
    second = run_test_py(*common)
    assert second.returncode == 0, second.stderr
    assert "seq_000: complete results found, skipped" in second.stderr
    assert (folder / "seq_000.txt").stat().st_mtime_ns == stamp
    res, times = read_results(folder, "seq_001")
    assert len(res) == len(times) == 12
    prediction = read_result_file(folder / "seq_001.txt", num_frames=12)  # the toolkit reads them back
    assert prediction.present.all() and np.allclose(prediction.boxes, res) and prediction.fps is not None


def test_command_reports_missing_checkpoint_in_one_line(tiny_antiuav: Path, tmp_path: Path) -> None:
    done = run_test_py("--dataset_root", str(tiny_antiuav), "--checkpoint", str(tmp_path / "none.pth.tar"),
                       "--save_dir", str(tmp_path), "--device", "cpu")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("error: ") and "none.pth.tar" in done.stderr
    assert not (tmp_path / "test").exists()
