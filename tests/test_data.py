"""Training data pipeline: dataset reading, bad input, sampler, processing, loaders (tiny crops, search 64)."""
from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from lib.config.ostrack.config import default_config
from lib.train.admin.environment import EnvSettings, env_settings
from lib.train.base_functions import build_dataloaders, build_sampler, names2datasets
from lib.train.data.processing import RawSample, TrackingProcessing
from lib.train.dataset.antiuav410 import AntiUAV410, read_rgb_frame
from lib.utils.antiuav_io import frame_files
from lib.utils.errors import ConfigError, DataError

MEAN = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
TARGET_LEVEL = 0.65  # the tiny target is 200/255, the sky about 90/255


def make_cfg(**options: object) -> object:
    """Defaults with small crops and batches; ``options`` maps dotted keys to values."""
    cfg = default_config()
    base = {"DATA.SEARCH.SIZE": 64, "DATA.TEMPLATE.SIZE": 32, "DATA.MAX_SAMPLE_INTERVAL": 5,
            "DATA.TRAIN.SAMPLE_PER_EPOCH": 16, "DATA.VAL.SAMPLE_PER_EPOCH": 8, "DATA.NEG_RATIO": 0.3,
            "TRAIN.BATCH_SIZE": 4, "TRAIN.NUM_WORKER": 0, "DATA.HISTORY.MAX_GAP": 2}
    for key, value in {**base, **options}.items():
        *parents, leaf = key.split(".")
        node = cfg
        for part in parents:
            node = node[part]
        node[leaf] = value
    return cfg


def settings_for(root: Path) -> EnvSettings:
    return dataclasses.replace(env_settings(), antiuav410_dir=root, synth_ir_dir=root)


def denormalise(images: torch.Tensor) -> torch.Tensor:
    """(..., 3, H, W) normalised -> values in [0, 1]."""
    return images * STD + MEAN


def no_aug(**options: object) -> object:
    return make_cfg(**{"DATA.AUG.GRAY_PROB": 0.0, "DATA.AUG.BRIGHTNESS_JITTER": 0.0, "DATA.AUG.FLIP_PROB": 0.0,
                       **options})


@pytest.fixture()
def own_copy(tiny_antiuav: Path, tmp_path: Path) -> Path:
    """A private copy of the tiny dataset that a test may damage."""
    return Path(shutil.copytree(tiny_antiuav, tmp_path / "copy"))


# ---------------------------------------------------------------- dataset reading

def test_dataset_reads_labels_and_frames(tiny_antiuav: Path) -> None:
    ds = AntiUAV410(tiny_antiuav, "train", "ANTIUAV410_train")
    assert ds.get_num_sequences() == 3 and ds.get_sequence_name(1) == "seq_001"
    labels = json.loads((tiny_antiuav / "train" / "seq_001" / "IR_label.json").read_text())
    info = ds.get_sequence_info(1)
    assert info["bbox"].dtype == torch.float32 and info["bbox"].shape == (12, 4)
    assert info["valid"].dtype == torch.bool and info["visible"].dtype == torch.bool
    assert not info["visible"][5] and not info["valid"][5] and int(info["visible"].sum()) == 11
    np.testing.assert_allclose(info["bbox"][0].numpy(), labels["gt_rect"][0], atol=1e-4)
    frames, anno = ds.get_frames(1, [0, 5, 0], info)
    assert len(frames) == 3 and frames[0].shape == (128, 160, 3) and frames[0].dtype == np.uint8
    x, y, w, h = (int(round(v)) for v in labels["gt_rect"][0])
    assert frames[0][y + 2:y + h - 2, x + 2:x + w - 2].mean() > 180
    assert torch.equal(anno["bbox"][2], info["bbox"][0])


def test_frame_conversions_to_rgb(tmp_path: Path) -> None:
    grey16 = np.full((6, 8), 65535, np.uint16)
    bgra = np.zeros((6, 8, 4), np.uint8)
    bgra[..., 0] = 255  # blue
    cv2.imwrite(str(tmp_path / "g16.png"), grey16)
    cv2.imwrite(str(tmp_path / "grey.png"), np.full((6, 8), 7, np.uint8))
    cv2.imwrite(str(tmp_path / "bgra.png"), bgra)
    assert (read_rgb_frame(tmp_path / "g16.png") == 255).all()
    assert read_rgb_frame(tmp_path / "grey.png").shape == (6, 8, 3)
    rgb = read_rgb_frame(tmp_path / "bgra.png")
    assert rgb.shape == (6, 8, 3) and (rgb[..., 2] == 255).all() and (rgb[..., 0] == 0).all()


def test_names2datasets_and_unknown_name(tiny_antiuav: Path) -> None:
    datasets = names2datasets(["ANTIUAV410_val", "SYNTH_IR_test"], settings_for(tiny_antiuav))
    assert [d.get_name() for d in datasets] == ["ANTIUAV410_val", "SYNTH_IR_test"]
    assert [len(d) for d in datasets] == [1, 2]
    with pytest.raises(ConfigError, match="DATA.TRAIN.DATASETS_NAME.*LASOT_train"):
        names2datasets(["LASOT_train"], settings_for(tiny_antiuav))


# ---------------------------------------------------------------- bad input

def test_missing_and_empty_root(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=str(tmp_path / "nowhere" / "train")):
        AntiUAV410(tmp_path / "nowhere", "train", "ANTIUAV410_train")
    (tmp_path / "empty" / "train").mkdir(parents=True)
    with pytest.raises(DataError, match="holds no sequences"):
        build_dataloaders(make_cfg(), seed=0, settings=settings_for(tmp_path / "empty"))


def test_sequence_without_labels(own_copy: Path) -> None:
    (own_copy / "train" / "seq_002" / "IR_label.json").unlink()
    with pytest.raises(DataError, match="seq_002.*IR_label.json"):
        AntiUAV410(own_copy, "train", "ANTIUAV410_train")


def test_label_length_differs_from_frames(own_copy: Path) -> None:
    seq = own_copy / "train" / "seq_000"
    shutil.copy(seq / "000012.jpg", seq / "000013.jpg")
    with pytest.raises(DataError, match="seq_000.*12 frames but the sequence has 13"):
        AntiUAV410(own_copy, "train", "ANTIUAV410_train")
    for name in ("000013.jpg", "000012.jpg"):
        (seq / name).unlink()
    (seq / "000011.jpg").rename(seq / "last.jpg")
    with pytest.raises(DataError, match="seq_000.*12 frames but the sequence has 11"):
        AntiUAV410(own_copy, "train", "ANTIUAV410_train")


def test_frame_files_of_unpadded_numbers_are_in_frame_order(tmp_path: Path) -> None:
    for name in ("10.jpg", "2.jpg", "1.jpg", "11.jpg", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in frame_files(tmp_path)] == ["1.jpg", "2.jpg", "10.jpg", "11.jpg"]
    (tmp_path / "cover.jpg").write_bytes(b"")
    assert [p.name for p in frame_files(tmp_path)] == ["1.jpg", "10.jpg", "11.jpg", "2.jpg", "cover.jpg"]


def test_missing_frame_files_keep_their_place(own_copy: Path, caplog: pytest.LogCaptureFixture) -> None:
    seq = own_copy / "train" / "seq_000"
    (seq / "000004.jpg").unlink()
    (seq / "000012.jpg").unlink()
    with caplog.at_level(logging.WARNING, logger="lib.utils.antiuav_io"):
        dataset = AntiUAV410(own_copy, "train", "ANTIUAV410_train")
    assert "2 of 12 frame files missing (first: 000004.jpg)" in caplog.text
    assert [dataset.frame_path(0, i).name for i in (2, 3, 4, 11)] == ["000003.jpg", "000004.jpg", "000005.jpg",
                                                                      "000012.jpg"]
    with pytest.raises(DataError, match="000004.jpg: cannot read image"):
        dataset.get_frames(0, [3])


def test_a_series_numbered_from_zero_keeps_its_numbers(own_copy: Path) -> None:
    seq = own_copy / "train" / "seq_000"
    for number in range(1, 13):
        (seq / f"{number:06d}.jpg").rename(seq / f"{number - 1:06d}.jpg")
    (seq / "000005.jpg").unlink()
    dataset = AntiUAV410(own_copy, "train", "ANTIUAV410_train")
    assert [dataset.frame_path(0, i).name for i in (0, 5, 6, 11)] == ["000000.jpg", "000005.jpg", "000006.jpg",
                                                                      "000011.jpg"]


def test_unreadable_frames_are_skipped_and_counted(own_copy: Path, caplog: pytest.LogCaptureFixture) -> None:
    seq = own_copy / "train" / "seq_000"
    (seq / "000003.jpg").write_bytes(b"not a jpeg at all")
    data = (seq / "000008.jpg").read_bytes()
    (seq / "000008.jpg").write_bytes(data[: len(data) // 2])  # truncated: OpenCV alone would decode it
    (seq / "000010.jpg").unlink()
    cfg = make_cfg(**{"DATA.TRAIN.DATASETS_NAME": ["ANTIUAV410_train"]})
    sampler = build_sampler(cfg, "TRAIN", seed=0, settings=settings_for(own_copy))
    with caplog.at_level(logging.WARNING, logger="lib.train.data.sampler"):
        samples = [sampler[(0, i)] for i in range(40)]
    skipped = sum(int(s["skipped"]) for s in samples)
    assert skipped > 0 and skipped == len([r for r in caplog.records if "skipping" in r.getMessage()])
    assert "000003.jpg" in caplog.text and "000008.jpg" in caplog.text and "truncated" in caplog.text
    assert "000010.jpg: cannot read image" in caplog.text
    assert all(torch.isfinite(s["search_images"]).all() for s in samples)


def test_all_frames_unreadable_raises(own_copy: Path) -> None:
    for split in ("train", "val"):
        for frame in (own_copy / split).glob("*/*.jpg"):
            frame.write_bytes(b"broken")
    sampler = build_sampler(make_cfg(), "VAL", seed=0, settings=settings_for(own_copy))
    with pytest.raises(DataError, match="100 consecutive.*unreadable"):
        sampler[0]


def test_bad_ratio_and_too_few_samples(tiny_antiuav: Path) -> None:
    with pytest.raises(ConfigError, match="DATA.TRAIN.DATASETS_RATIO"):
        build_dataloaders(make_cfg(**{"DATA.TRAIN.DATASETS_RATIO": [1, 1]}), 0, settings=settings_for(tiny_antiuav))
    with pytest.raises(ConfigError, match="DATA.VAL.SAMPLE_PER_EPOCH"):
        build_dataloaders(make_cfg(**{"DATA.VAL.SAMPLE_PER_EPOCH": 3}), 0, settings=settings_for(tiny_antiuav))


# ---------------------------------------------------------------- loaders and determinism

EXPECTED = {"template_images": ((4, 3, 32, 32), torch.float32), "template_anno": ((4, 4), torch.float32),
            "search_images": ((4, 3, 64, 64), torch.float32), "search_anno": ((4, 4), torch.float32),
            "history_images": ((4, 3, 64, 64), torch.float32), "history_anno": ((4, 4), torch.float32),
            "history_valid": ((4,), torch.bool), "positive": ((4,), torch.bool), "skipped": ((4,), torch.int64)}


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_batch_keys_shapes_dtypes_and_lengths(tiny_antiuav: Path) -> None:
    train, val = build_dataloaders(make_cfg(), seed=0, settings=settings_for(tiny_antiuav))
    assert len(train) == 4 and len(val) == 2
    batch = next(iter(train))
    assert {k: (tuple(v.shape), v.dtype) for k, v in batch.items()} == EXPECTED
    values = denormalise(batch["search_images"])
    assert values.min() >= -1e-5 and values.max() <= 1 + 1e-5
    assert torch.equal(batch["search_anno"][~batch["positive"]], torch.zeros(int((~batch["positive"]).sum()), 4))
    train2, _ = build_dataloaders(make_cfg(), seed=0, rank=1, world_size=2, settings=settings_for(tiny_antiuav))
    assert len(train2) == 16 // (4 * 2)


def test_same_seed_same_batches_any_worker_count(tiny_antiuav: Path) -> None:
    settings = settings_for(tiny_antiuav)
    train0, val0 = build_dataloaders(make_cfg(), seed=3, settings=settings)
    train2, val2 = build_dataloaders(make_cfg(**{"TRAIN.NUM_WORKER": 2}), seed=3, settings=settings)
    for epoch in (0, 1):
        train0.set_epoch(epoch)
        train2.set_epoch(epoch)
        batches0, batches2 = list(train0), list(train2)
        assert len(batches0) == len(batches2) == 16 // 4
        for a, b in zip(batches0, batches2):
            assert_same(a, b)
    train0.set_epoch(0)
    first = next(iter(train0))
    train0.set_epoch(1)
    later = next(iter(train0))
    assert not torch.equal(first["search_images"], later["search_images"])
    other, _ = build_dataloaders(make_cfg(), seed=4, settings=settings)
    assert not torch.equal(first["search_images"], next(iter(other))["search_images"])
    val0.set_epoch(5)
    assert_same(next(iter(val0)), next(iter(val2)))


WORKERS_AFTER_THREADED_WORK = """
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path[:0] = [{root!r}, {tests!r}]
from conftest import write_tiny_dataset
from lib.registry import get_script
from lib.train.admin.environment import make_settings
from lib.train.base_functions import build_dataloaders


def main() -> None:
    root = Path(sys.argv[1])
    write_tiny_dataset(root / "Anti-UAV410", {{"train": 2, "val": 1}})
    image = np.random.default_rng(0).random((1500, 1500), dtype=np.float32)
    for _ in range(3):  # OpenCV's thread pool is now running in this process, as after tracking
        cv2.GaussianBlur(cv2.resize(image, (1200, 1200)), (15, 15), 3)
    cfg = get_script("ostrack").load_config("vit_tiny_synth", [
        "DATA.TRAIN.DATASETS_NAME=[ANTIUAV410_train]", "DATA.VAL.DATASETS_NAME=[ANTIUAV410_val]",
        "TRAIN.NUM_WORKER=2", "TRAIN.BATCH_SIZE=2", "DATA.TRAIN.SAMPLE_PER_EPOCH=4", "DATA.VAL.SAMPLE_PER_EPOCH=2"])
    train, _ = build_dataloaders(cfg, 0, settings=make_settings(root, root, root / "out"))
    train.set_epoch(1)
    print(tuple(next(iter(train))["search_images"].shape))


if __name__ == "__main__":
    main()
"""


def test_workers_start_after_multithreaded_work_in_the_parent(tmp_path: Path) -> None:
    """Forked workers hang in OpenCV once the parent has used its thread pool (train, track, train again in one
    process, as the study does); the loader starts its workers as fresh interpreters instead."""
    script = tmp_path / "workers_after_threads.py"
    tests = Path(__file__).resolve().parent
    script.write_text(WORKERS_AFTER_THREADED_WORK.format(root=str(tests.parent), tests=str(tests)))
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "data")], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "(2, 3, 128, 128)"


def test_ranks_split_the_epoch(tiny_antiuav: Path) -> None:
    settings = settings_for(tiny_antiuav)
    cfg = make_cfg(**{"TRAIN.BATCH_SIZE": 2})
    single = build_sampler(cfg, "TRAIN", seed=1, settings=settings)
    for rank in (0, 1):
        train, _ = build_dataloaders(cfg, seed=1, rank=rank, world_size=2, settings=settings)
        train.set_epoch(2)
        batch = next(iter(train))
        expected = [single[(2, i)] for i in (rank, rank + 2)]
        assert torch.equal(batch["search_images"], torch.stack([e["search_images"] for e in expected]))


# ---------------------------------------------------------------- sampling and processing

def test_negative_ratio_and_negatives_hold_no_target(tiny_antiuav: Path) -> None:
    cfg = no_aug(**{"DATA.TRAIN.SAMPLE_PER_EPOCH": 300, "DATA.SEARCH.CENTER_JITTER": 4.5})
    sampler = build_sampler(cfg, "TRAIN", seed=0, settings=settings_for(tiny_antiuav))
    samples = [sampler[i] for i in range(300)]
    negatives = [s for s in samples if not s["positive"]]
    assert 0.22 < len(negatives) / len(samples) < 0.38
    for s in samples:
        peak = denormalise(s["search_images"]).amax()
        assert (peak > TARGET_LEVEL) == bool(s["positive"])
        if s["positive"]:
            cx, cy = s["search_anno"][:2] + 0.5 * s["search_anno"][2:]
            assert 0 <= cx < 1 and 0 <= cy < 1
        else:
            assert torch.equal(s["search_anno"], torch.zeros(4))
    template_peaks = torch.stack([denormalise(s["template_images"]).amax() for s in samples])
    assert (template_peaks > TARGET_LEVEL).all()


def test_box_mapping_puts_the_target_under_its_box(tiny_antiuav: Path) -> None:
    sampler = build_sampler(no_aug(), "TRAIN", seed=5, settings=settings_for(tiny_antiuav))
    checked = 0
    for i in range(30):
        s = sampler[i]
        for images, anno, ok in (("search_images", "search_anno", s["positive"]),
                                 ("history_images", "history_anno", s["history_valid"]),
                                 ("template_images", "template_anno", True)):
            size = s[images].shape[-1]
            x, y, w, h = (s[anno] * size).tolist()
            x0, y0, x1, y1 = int(x + 0.3 * w), int(y + 0.3 * h), int(x + 0.7 * w), int(y + 0.7 * h)
            if ok and 0 <= min(x0, y0) and max(x1, y1) <= size and x1 > x0 and y1 > y0:
                assert denormalise(s[images])[0, y0:y1, x0:x1].mean() > TARGET_LEVEL
                checked += 1
    assert checked > 40


def raw_pair(seed: int = 0) -> RawSample:
    """A static noisy frame used as both search and history frame, with two different boxes."""
    image = np.random.default_rng(seed).integers(0, 255, (90, 120, 3), dtype=np.uint8)
    return RawSample(template_image=image, template_box=np.array([50.0, 40, 10, 8]), search_image=image,
                     search_box=np.array([52.0, 41, 10, 8]), history_image=image.copy(),
                     history_box=np.array([47.0, 39, 10, 8]), positive=True)


def processing(cfg: object) -> TrackingProcessing:
    return TrackingProcessing.from_cfg(cfg, training=True)


def test_history_uses_exactly_the_search_window() -> None:
    cfg = make_cfg(**{"DATA.AUG.GRAY_PROB": 0.5, "DATA.AUG.FLIP_PROB": 0.5})
    for seed in range(6):
        out = processing(cfg)(raw_pair(), np.random.default_rng(seed))
        assert torch.equal(out["search_images"], out["history_images"])
        search, history = out["search_anno"].double(), out["history_anno"].double()
        side = 10.0 / search[2]  # window side in image pixels: the boxes are 10 px wide
        shift = (history[:2] - search[:2]) * side  # image boxes differ by (-5, -2); a flip negates x
        assert torch.allclose(shift.abs(), torch.tensor([5.0, 2.0], dtype=torch.float64), atol=1e-4)
        assert torch.allclose(history[2:], search[2:])
        assert bool(out["history_valid"]) and bool(out["positive"])


def test_flip_and_brightness_are_shared_by_search_and_history() -> None:
    plain = make_cfg(**{"DATA.AUG.GRAY_PROB": 0.0, "DATA.AUG.FLIP_PROB": 0.0, "DATA.AUG.BRIGHTNESS_JITTER": 0.3})
    flipped = make_cfg(**{"DATA.AUG.GRAY_PROB": 0.0, "DATA.AUG.FLIP_PROB": 1.0, "DATA.AUG.BRIGHTNESS_JITTER": 0.3})
    a = processing(plain)(raw_pair(), np.random.default_rng(7))
    b = processing(flipped)(raw_pair(), np.random.default_rng(7))
    for key in ("search_images", "history_images", "template_images"):
        assert torch.allclose(b[key], a[key].flip(-1), atol=1e-6)
    for key in ("search_anno", "history_anno", "template_anno"):
        assert torch.allclose(b[key][0], 1 - a[key][0] - a[key][2], atol=1e-6)
        assert torch.equal(b[key][1:], a[key][1:])
    assert torch.equal(b["search_images"], b["history_images"])
    unjittered = processing(make_cfg(**{"DATA.AUG.BRIGHTNESS_JITTER": 0.0, "DATA.AUG.FLIP_PROB": 0.0,
                                        "DATA.AUG.GRAY_PROB": 0.0}))(raw_pair(), np.random.default_rng(7))
    assert not torch.allclose(a["search_images"], unjittered["search_images"])


def test_history_gap_and_absent_history(tiny_antiuav: Path) -> None:
    sampler = build_sampler(no_aug(**{"DATA.NEG_RATIO": 0.0, "DATA.HISTORY.MAX_GAP": 3}), "TRAIN", seed=2,
                            settings=settings_for(tiny_antiuav))
    rng_plans = [sampler.plan(sampler.datasets[0], np.random.default_rng(i)) for i in range(200)]
    gaps = {p.search - p.history for p in rng_plans if p.search >= 3}
    assert gaps == {1, 2, 3}
    assert all(p.search > p.template for p in rng_plans if p.template < 11)
    raw = raw_pair()
    raw.history_box = None
    out = processing(no_aug())(raw, np.random.default_rng(0))
    assert not out["history_valid"] and torch.equal(out["history_anno"], torch.zeros(4))


def test_negatives_prefer_a_near_absent_frame(tiny_antiuav: Path) -> None:
    sampler = build_sampler(no_aug(**{"DATA.NEG_RATIO": 1.0}), "TRAIN", seed=0, settings=settings_for(tiny_antiuav))
    plans = [sampler.plan(sampler.datasets[0], np.random.default_rng(i)) for i in range(100)]
    assert not any(p.positive for p in plans)
    near_absent = [p for p in plans if p.seq_id == 1 and abs(p.template - 5) <= 5]
    assert near_absent and all(p.search == 5 and not p.search_labelled for p in near_absent)
    assert all(p.search_labelled for p in plans if p.seq_id != 1)
    sample = sampler[0]
    assert not sample["positive"] and torch.equal(sample["search_anno"], torch.zeros(4))
