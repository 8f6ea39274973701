"""Synthetic benchmark: determinism, Anti-UAV410 layout, attribute rules, calibration, CLI errors, resume."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from lib.synthetic import FrameRange, generate_dataset, iter_sequence, simulate_sequence
from lib.synthetic.montage import make_montage
from lib.synthetic.stats import CHECKS, compute_statistics, read_dataset
from lib.synthetic.target import CROSSOVER_TROUGHS, contrast_path
from lib.synthetic import writer
from lib.synthetic.writer import CONFIG_FILE
from lib.test.evaluation.datasets import get_dataset
from lib.train.dataset.antiuav410 import AntiUAV410
from lib.utils.antiuav_io import (ATTRIBUTES, INCOMPLETE_MARKER, list_sequences, load_sequence, parse_labels,
                                  read_attributes)
from lib.utils.errors import CmrError, DataError

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tracking" / "make_synthetic.py"
SMALL = FrameRange(5, 5)


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def small_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "a"
    generate_dataset(out, 3, [("train", 2), ("test", 1)], SMALL, progress=False)
    return out


def test_same_seed_same_bytes(small_set: Path, tmp_path: Path) -> None:
    generate_dataset(tmp_path / "b", 3, [("train", 2), ("test", 1)], SMALL, progress=False)
    first, second = _files(small_set), _files(tmp_path / "b")
    assert first == second and len(first) == 3 * (5 + 2) + 1
    generate_dataset(tmp_path / "c", 4, [("train", 1)], SMALL, progress=False)
    assert _files(tmp_path / "c")["train/synth_train_0000/000003.jpg"] != first["train/synth_train_0000/000003.jpg"]


def test_layout_read_by_antiuav_io(small_set: Path) -> None:
    names = list_sequences(small_set / "train")
    assert names == ["synth_train_0000", "synth_train_0001"]
    frames, labels = load_sequence(small_set / "train" / names[0])
    assert [p.name for p in frames] == [f"{i:06d}.jpg" for i in range(1, 6)] and len(labels) == 5
    sim = simulate_sequence(3, "train", 0, SMALL)
    np.testing.assert_allclose(labels.boxes, np.round(sim.boxes, 2), atol=1e-6)
    flags = read_attributes(small_set / "train" / "att" / f"{names[0]}.txt")
    assert flags == sim.attributes and list(flags) == list(ATTRIBUTES)
    import cv2
    image = cv2.imread(str(frames[0]), cv2.IMREAD_UNCHANGED)
    assert image.shape == (512, 640, 3) and image.dtype == np.uint8
    assert np.abs(image[..., 0].astype(int) - image[..., 2]).max() <= 2


def test_platform_dataset_classes_read_the_output(small_set: Path) -> None:
    """The training dataset class and the test-time dataset read the generator's output unchanged."""
    train = AntiUAV410(small_set, "train", "SYNTH_IR_train")
    assert train.get_num_sequences() == 2 and train.get_sequence_name(0) == "synth_train_0000"
    frames, anno = train.get_frames(0, [0, 4])
    assert len(frames) == 2 and frames[0].shape == (512, 640, 3) and len(anno["bbox"]) == 2
    test = get_dataset("synth_ir_test", root=small_set)
    assert [seq.name for seq in test] == ["synth_test_0000"] and test[0].attributes is not None
    assert sum(1 for _ in test[0].iter_frames()) == test[0].num_frames == 5


def test_in_memory_api_matches_labels() -> None:
    items = list(iter_sequence(3, "train", 0, SMALL))
    sim = simulate_sequence(3, "train", 0, SMALL)
    assert len(items) == 5 and all(f.shape == (512, 640, 3) and f.dtype == np.uint8 for f, _, _ in items)
    assert [e for _, e, _ in items] == sim.label_json()["exist"]


@pytest.fixture(scope="module")
def simulated() -> list:
    return [simulate_sequence(0, "train", i, FrameRange(150, 150)) for i in range(48)]


def test_attributes_agree_with_labels(simulated: list) -> None:
    ov = [s for s in simulated if s.attributes["OV"]]
    oc = [s for s in simulated if s.attributes["OC"]]
    assert ov and oc
    for sim in simulated:
        absent = ~sim.exist
        assert sim.attributes["OV"] == bool((absent & sim.outside).any())
        assert sim.attributes["OC"] == bool((absent & ~sim.outside).any())
        centre = sim.image_centre
        inside = (centre[:, 0] >= 0) & (centre[:, 0] < 640) & (centre[:, 1] >= 0) & (centre[:, 1] < 512)
        assert np.array_equal(inside, ~sim.outside)
        area = sim.boxes[sim.exist, 2] * sim.boxes[sim.exist, 3]
        shares = [np.mean(area < 100), np.mean((area >= 100) & (area < 400)), np.mean((area >= 400) & (area < 1600)),
                  np.mean(area >= 1600)]
        assert [sim.attributes[k] for k in ("TS", "SS", "MS", "NS")] == [bool(v >= 0.10) for v in shares]
        assert np.all(sim.boxes[~sim.exist] == 0)
        assert np.all(sim.boxes[sim.exist, :2] >= 0) and np.all(sim.boxes[sim.exist, 2:] > 0)
        assert np.all(sim.boxes[sim.exist, 0] + sim.boxes[sim.exist, 2] <= 640 + 1e-6)


def test_statistics_within_tolerances(simulated: list) -> None:
    labels = [parse_labels(s.label_json(), s.name) for s in simulated]
    stats = compute_statistics(labels, [s.attributes for s in simulated])
    failed = [(c.key, stats[c.key]) for c in CHECKS if c.passes(stats[c.key]) is False]
    assert not failed
    assert sum(c.passes(stats[c.key]) is True for c in CHECKS) == 17


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args", [("--frames", "0"), ("--splits", "train=x"), ("--frames", "9:3"), ("--frames", "²")])
def test_bad_arguments_one_line_error(args: tuple[str, ...], tmp_path: Path) -> None:
    result = _run("--out", str(tmp_path / "o"), *args)
    assert result.returncode != 0 and result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_unwritable_output_and_stats_cli(small_set: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = _run("--out", str(blocker / "sub"), "--splits", "t=1", "--frames", "3", "--no-progress")
    assert result.returncode != 0 and result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    result = _run("--stats", str(small_set))
    assert result.returncode == 0 and "attribute share TC" in result.stdout and "3 sequences" in result.stdout


def test_resume_keeps_complete_and_replaces_incomplete(small_set: Path, tmp_path: Path) -> None:
    out = tmp_path / "r"
    generate_dataset(out, 3, [("train", 2), ("test", 1)], SMALL, progress=False)
    reference = _files(out)
    kept = out / "train" / "synth_train_0000" / "000001.jpg"
    inode = kept.stat().st_ino
    (out / "train" / "synth_train_0001" / "000004.jpg").unlink()
    (out / "train" / ".tmp-synth_train_0002").mkdir()
    (out / "test" / ".old-synth_test_0000").mkdir()  # left by a kill while a sequence was being replaced
    counts = generate_dataset(out, 3, [("train", 2), ("test", 1)], SMALL, progress=False)
    assert counts == {"written": 1, "kept": 2, "others": 0}
    assert not [p for p in out.glob("*/.*-synth_*")]
    assert kept.stat().st_ino == inode
    assert _files(out) == reference
    with pytest.raises(CmrError, match=CONFIG_FILE):
        generate_dataset(out, 4, [("train", 1)], SMALL, progress=False)


def test_read_dataset_one_split(small_set: Path) -> None:
    labels, attributes = read_dataset(small_set / "train")
    assert len(labels) == 2 and len(attributes) == 2


def test_the_montage_is_written_whole_as_a_png_grid(tmp_path: Path) -> None:
    path = make_montage(tmp_path / "docs" / "montage.png", picks=((0, 3), (1, 5), (2, 1)),
                        frames=FrameRange(8, 8), columns=2, scale=0.25)
    image = cv2.imread(str(path))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert image.shape == (2 * 128, 2 * 160, 3)  # 640x512 frames at a quarter, 3 tiles padded to a 2x2 grid
    assert not image[128:, 160:].any() and image[:128, :160].any()
    assert sorted(p.name for p in path.parent.iterdir()) == ["montage.png"]


def test_invert_crossovers_change_only_the_trough_depth(simulated: list) -> None:
    for sim in simulated:
        inverted = simulate_sequence(0, "train", int(sim.name.rsplit("_", 1)[1]), FrameRange(150, 150), "invert")
        assert inverted.label_json() == sim.label_json() and inverted.attributes == sim.attributes
        assert np.array_equal(inverted.target.contrast, sim.target.contrast) != sim.plan.tc
    (fade_lo, fade_hi), (lo, hi) = CROSSOVER_TROUGHS["fade"], CROSSOVER_TROUGHS["invert"]
    for seed in range(20):
        base = contrast_path(np.random.default_rng(seed), 150, False)
        fade = contrast_path(np.random.default_rng(seed), 150, True, "fade")
        inverted = contrast_path(np.random.default_rng(seed), 150, True, "invert")
        untouched = np.isclose(fade, base)
        assert untouched.any() and not untouched.all()
        np.testing.assert_allclose(inverted[untouched], base[untouched])
        fade_trough, trough = fade.min() / base.mean(), inverted.min() / base.mean()
        assert lo - 1e-9 <= trough <= hi + 1e-9
        assert (trough - lo) / (hi - lo) == pytest.approx((fade_trough - fade_lo) / (fade_hi - fade_lo))


def test_the_crossover_model_is_recorded_and_a_rerun_with_another_is_refused(tmp_path: Path) -> None:
    default = tmp_path / "fade"
    generate_dataset(default, 3, [("test", 1)], SMALL, progress=False)
    assert "crossover" not in json.loads((default / CONFIG_FILE).read_text())
    out = tmp_path / "invert"
    result = _run("--out", str(out), "--seed", "3", "--splits", "test=1", "--frames", "5", "--crossover", "invert",
                  "--no-progress")
    assert result.returncode == 0, result.stderr
    assert json.loads((out / CONFIG_FILE).read_text())["crossover"] == "invert"
    with pytest.raises(CmrError, match="use another --out"):
        generate_dataset(out, 3, [("test", 1)], SMALL, progress=False)
    with pytest.raises(CmrError, match="--crossover: crossover model must be one of fade, invert, got 'none'"):
        generate_dataset(tmp_path / "x", 3, [("test", 1)], SMALL, progress=False, crossover="none")
    assert not (tmp_path / "x").exists()
    result = _run("--out", str(tmp_path / "y"), "--crossover", "none")
    assert result.returncode != 0 and not (tmp_path / "y").exists()


def test_an_interrupted_generation_is_refused_by_readers_until_a_rerun_completes_it(
        small_set: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "a"
    real_write = writer.write_sequence
    written = []

    def interrupted(split_dir, sim, *args):
        if len(written) == 1:
            raise KeyboardInterrupt
        written.append(sim.name)
        real_write(split_dir, sim, *args)

    monkeypatch.setattr(writer, "write_sequence", interrupted)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(out, 3, [("train", 2), ("test", 1)], SMALL, progress=False)
    assert (out / INCOMPLETE_MARKER).exists() and (out / "train" / "synth_train_0000").is_dir()
    for read in (lambda: list_sequences(out / "train"), lambda: get_dataset("synth_ir_train", root=out),
                 lambda: AntiUAV410(out, "train", "SYNTH_IR_train")):
        with pytest.raises(DataError, match=f"{out}: its generation has not completed"):
            read()
    monkeypatch.setattr(writer, "write_sequence", real_write)
    assert generate_dataset(out, 3, [("train", 2), ("test", 1)], SMALL, progress=False) == {
        "written": 2, "kept": 1, "others": 0}
    assert not (out / INCOMPLETE_MARKER).exists() and _files(out) == _files(small_set)


def test_a_folder_that_is_not_a_benchmark_is_refused_and_a_smaller_rerun_names_the_rest(tmp_path: Path) -> None:
    real = tmp_path / "Anti-UAV410"
    (real / "test" / "20190925_real_1").mkdir(parents=True)
    with pytest.raises(CmrError, match="Anti-UAV410: not empty and holds no synth_config.json, so not a synthetic "
                                       "benchmark"):
        generate_dataset(real, 0, [("test", 1)], SMALL, progress=False)
    assert sorted(p.name for p in (real / "test").iterdir()) == ["20190925_real_1"]
    out = tmp_path / "b"
    generate_dataset(out, 0, [("test", 3)], FrameRange(3, 3), progress=False)
    assert generate_dataset(out, 0, [("test", 1)], FrameRange(3, 3), progress=False) == {
        "written": 0, "kept": 1, "others": 2}


def test_two_frame_sequences_with_exits_are_written(tmp_path: Path) -> None:
    """Seed 7's val split stages an exit from the frame (OV), which needs a start frame inside a 2-frame sequence."""
    out = tmp_path / "two"
    generate_dataset(out, 7, [("val", 2)], FrameRange(2, 2), progress=False)
    assert [len(load_sequence(out / "val" / name)[0]) for name in list_sequences(out / "val")] == [2, 2]
