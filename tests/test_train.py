"""Training: heatmaps, focal loss, the ostrack actor, optimisation, the trainer's checkpoints/resume, the CLI."""
from __future__ import annotations

import dataclasses
import logging
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import ROOT, TINY_MODEL_OPTIONS, write_tiny_dataset
from lib.config.core import ConfigNode
from lib.registry import get_script
from lib.train.admin.environment import make_settings
from lib.train.base_functions import build_dataloaders
from lib.train.optimization import get_optimizer_scheduler
from lib.train.trainers import LTRTrainer, TrainSettings
from lib.train.trainers.base_trainer import RESEED_STRIDE, LossLog, read_loss_log
from lib.train.trainers.ltr_trainer import amp_dtype, cpu_has_bf16
from lib.utils.checkpoint import safe_load
from lib.utils.errors import CheckpointError, ConfigError, DataError
from lib.utils.focal_loss import focal_loss
from lib.utils.heatmap import gaussian_radius, generate_heatmap

TINY = [*TINY_MODEL_OPTIONS, "DATA.TRAIN.SAMPLE_PER_EPOCH=12", "TRAIN.EPOCH=2"]


def tiny_cfg(*extra: str) -> ConfigNode:
    return get_script("ostrack").load_config("vit_tiny_synth", TINY + list(extra))


@pytest.fixture(scope="module")
def data_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``<tmp>/Anti-UAV410/{train,val}``, the layout ``CMRTRACK_DATA_DIR`` points at."""
    root = tmp_path_factory.mktemp("train_data")
    write_tiny_dataset(root / "Anti-UAV410", {"train": 2, "val": 1})
    return root


def fixed_batch(batch: int = 4, negatives: int = 1) -> dict[str, torch.Tensor]:
    """Template 32, search 64 crops with a bright square; the last ``negatives`` samples are negatives."""
    gen = torch.Generator().manual_seed(0)
    search = torch.rand(batch, 3, 64, 64, generator=gen) * 0.2
    anno = torch.tensor([[0.3 + 0.05 * i, 0.4, 0.15, 0.12] for i in range(batch)])
    positive = torch.arange(batch) < batch - negatives
    for i in range(batch):
        if positive[i]:
            x, y, w, h = (anno[i] * 64).round().int().tolist()
            search[i, :, y:y + h, x:x + w] = 1.0
    anno[~positive] = 0.0
    template = torch.rand(batch, 3, 32, 32, generator=gen) * 0.2
    template[:, :, 12:20, 12:20] = 1.0
    return {"template_images": template, "template_anno": torch.tensor([[0.375, 0.375, 0.25, 0.25]] * batch),
            "search_images": search, "search_anno": anno, "positive": positive}


# ---------------------------------------------------------------- heatmap and focal loss


def test_gaussian_radius_by_hand() -> None:
    # w = h = 8 cells: the third root (-22.4 + sqrt(22.4^2 + 4 * 2.8 * 0.3 * 64)) / 2 is the smallest
    expected = (-22.4 + math.sqrt(22.4 ** 2 + 4 * 2.8 * 0.3 * 64)) / 2
    assert gaussian_radius(torch.tensor([[8.0, 8.0]]))[0].item() == pytest.approx(expected, rel=1e-6)


def test_heatmap_by_hand() -> None:
    boxes = torch.tensor([[0.25, 0.25, 0.5, 0.5], [0.25, 0.25, 0.5, 0.5], [0.25, 0.25, 0.125, 0.125]])
    maps = generate_heatmap(boxes, 16, torch.tensor([True, False, True]))
    assert maps.shape == (3, 16, 16) and maps.dtype == torch.float32
    # box 8x8 cells centred at (8, 8): radius int(2.19) = 2, sigma = 5 / 6
    two_sigma_sq = 2 * (5 / 6) ** 2
    assert maps[0, 8, 8].item() == 1.0
    assert maps[0, 8, 9].item() == pytest.approx(math.exp(-1 / two_sigma_sq), rel=1e-6)
    assert maps[0, 6, 10].item() == pytest.approx(math.exp(-8 / two_sigma_sq), rel=1e-6)
    assert maps[0, 8, 11].item() == 0.0 and int((maps[0] > 0).sum()) == 25
    assert maps[1].abs().sum().item() == 0.0  # negative
    # box 2x2 cells at (4, 4): radius 0, a single peak at the rounded centre (5, 5)
    assert int((maps[2] > 0).sum()) == 1 and maps[2, 5, 5].item() == 1.0


def test_focal_loss_by_hand() -> None:
    pred = torch.tensor([[[[0.9, 0.2], [0.1, 0.5]]]])
    target = torch.tensor([[[[1.0, 0.5], [0.0, 0.0]]]])
    pos = math.log(0.9) * 0.1 ** 2
    neg = math.log(0.8) * 0.2 ** 2 * 0.5 ** 4 + math.log(0.9) * 0.1 ** 2 + math.log(0.5) * 0.5 ** 2
    assert focal_loss(pred, target).item() == pytest.approx(-(pos + neg), rel=1e-5)
    # no positive pixel: the sum is not normalised
    assert focal_loss(pred, torch.zeros_like(target)).item() == pytest.approx(
        -(math.log(0.1) * 0.81 + math.log(0.8) * 0.04 + math.log(0.9) * 0.01 + math.log(0.5) * 0.25), rel=1e-5)


def test_focal_loss_mask() -> None:
    pred = torch.tensor([[[[0.9, 0.2], [0.1, 0.5]]], [[[0.3, 0.6], [0.7, 0.2]]]], requires_grad=True)
    target = torch.tensor([[[[1.0, 0.5], [0.0, 0.0]]], [[[0.0, 1.0], [0.0, 0.3]]]])
    assert focal_loss(pred, target, torch.tensor([True, False])).item() == pytest.approx(
        focal_loss(pred[:1], target[:1]).item(), rel=1e-6)
    nothing = focal_loss(pred, target, torch.tensor([False, False]))
    nothing.backward()
    assert nothing.item() == 0.0 and pred.grad is not None


# ---------------------------------------------------------------- actor and optimisation


def test_actor_losses_finite_and_box_losses_ignore_negatives() -> None:
    cfg = tiny_cfg()
    torch.manual_seed(0)
    net = get_script("ostrack").build_model(cfg, training=True).eval()
    actor = get_script("ostrack").actor_class()(net, cfg)
    data = fixed_batch(negatives=2)
    loss, stats = actor(data)
    assert torch.isfinite(loss) and set(stats) == {"Loss/total", "Loss/giou", "Loss/l1", "Loss/location", "IoU"}
    assert stats["Loss/total"] == pytest.approx(
        2 * stats["Loss/giou"] + 5 * stats["Loss/l1"] + stats["Loss/location"], rel=1e-5)
    moved = dict(data, search_anno=data["search_anno"].clone())
    moved["search_anno"][~data["positive"]] = torch.tensor([0.1, 0.1, 0.5, 0.5])
    _, moved_stats = actor(moved)
    assert moved_stats["Loss/giou"] == stats["Loss/giou"] and moved_stats["Loss/l1"] == stats["Loss/l1"]
    _, negative_stats = actor(dict(data, positive=torch.zeros(4, dtype=torch.bool)))
    assert negative_stats["Loss/giou"] == 0.0 and negative_stats["Loss/l1"] == 0.0
    assert math.isfinite(negative_stats["Loss/location"])


def test_box_losses_by_hand_with_the_ground_truth_clamped_to_the_crop() -> None:
    actor = get_script("ostrack").actor_class()(torch.nn.Identity(), tiny_cfg())
    pred = torch.tensor([[[0.5, 0.5, 0.2, 0.2]], [[0.95, 0.95, 0.1, 0.1]], [[0.1, 0.1, 0.1, 0.1]]])  # cxcywh
    data = {"search_anno": torch.tensor([[0.45, 0.45, 0.2, 0.2], [0.9, 0.9, 0.2, 0.2], [0.0, 0.0, 0.5, 0.5]]),
            "positive": torch.tensor([True, True, False])}  # xywh; the second sticks out of the crop
    giou, l1, iou = actor.box_losses(pred, data)
    # sample 0: corners 0.4..0.6 against 0.45..0.65: overlap 0.15^2, union 0.08 - 0.0225, hull 0.25^2
    iou0 = 0.0225 / 0.0575
    giou0 = iou0 - (0.0625 - 0.0575) / 0.0625
    # sample 1: the ground truth clamped to 0.9..1.0 is exactly the prediction
    assert float(iou) == pytest.approx((iou0 + 1.0) / 2, abs=1e-6)
    assert float(giou) == pytest.approx(((1 - giou0) + 0.0) / 2, abs=1e-6)
    assert float(l1) == pytest.approx((4 * 0.05 + 0.0) / 8, abs=1e-6)


def test_loss_decreases_on_a_fixed_batch() -> None:
    cfg = tiny_cfg("TRAIN.LR=0.002")
    torch.manual_seed(0)
    net = get_script("ostrack").build_model(cfg, training=True)
    actor = get_script("ostrack").actor_class()(net, cfg)
    optimizer, _ = get_optimizer_scheduler(net, cfg)
    data, losses = fixed_batch(), []
    for _ in range(30):
        loss, _ = actor(data)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert all(math.isfinite(v) for v in losses)
    assert sum(losses[-5:]) / 5 < 0.75 * sum(losses[:5]) / 5 and losses[-1] < losses[0]


def test_optimizer_groups_and_schedules() -> None:
    cfg = tiny_cfg("TRAIN.LR=0.01", "TRAIN.BACKBONE_MULTIPLIER=0.1", "TRAIN.SCHEDULER.TYPE=step",
                   "TRAIN.LR_DROP_EPOCH=2", "TRAIN.EPOCH=4", "TRAIN.SCHEDULER.WARMUP_EPOCHS=1")
    net = get_script("ostrack").build_model(cfg, training=True)
    optimizer, scheduler = get_optimizer_scheduler(net, cfg)
    assert isinstance(optimizer, torch.optim.AdamW)
    groups = {g["name"]: g for g in optimizer.param_groups}
    assert set(groups) == {"backbone", "others"}
    assert {id(p) for p in groups["backbone"]["params"]} == {id(p) for p in net.backbone.parameters()}
    rates = []
    for _ in range(4):
        rates += [g["lr"] for g in optimizer.param_groups]
        optimizer.step()
        scheduler.step()
    assert rates == pytest.approx([0.005, 0.0005, 0.01, 0.001, 0.001, 0.0001, 0.001, 0.0001])
    cosine = tiny_cfg("TRAIN.LR=0.01", "TRAIN.SCHEDULER.TYPE=cosine", "TRAIN.EPOCH=4",
                      "TRAIN.SCHEDULER.MIN_LR_RATIO=0.1")
    optimizer, scheduler = get_optimizer_scheduler(net, cosine)
    optimizer.step()
    scheduler.step()
    scheduler.step()
    assert optimizer.param_groups[0]["lr"] == pytest.approx(0.01 * (0.1 + 0.9 * 0.5))


@pytest.mark.parametrize("option, key", [("TRAIN.OPTIMIZER=SGD", "TRAIN.OPTIMIZER"),
                                         ("TRAIN.SCHEDULER.TYPE=poly", "TRAIN.SCHEDULER.TYPE")])
def test_unknown_optimizer_or_schedule(option: str, key: str) -> None:
    net = torch.nn.Linear(2, 2)
    with pytest.raises(ConfigError, match=key):
        get_optimizer_scheduler(net, tiny_cfg(option))


def test_amp_dtype_rules() -> None:
    cpu = torch.device("cpu")
    assert amp_dtype(tiny_cfg(), cpu) is None
    assert amp_dtype(tiny_cfg("TRAIN.AMP=true"), cpu) == (torch.bfloat16 if cpu_has_bf16() else None)
    with pytest.raises(ConfigError, match="TRAIN.AMP_DTYPE"):
        amp_dtype(tiny_cfg("TRAIN.AMP=true", "TRAIN.AMP_DTYPE=fp16"), cpu)


# ---------------------------------------------------------------- trainer: checkpoints and resume


class CrashingLoader:
    """A train loader that raises in ``epoch`` at ``iteration`` (a simulated kill mid-epoch)."""

    def __init__(self, loader, epoch: int, iteration: int) -> None:
        self.loader, self.crash_epoch, self.iteration, self.epoch = loader, epoch, iteration, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch
        self.loader.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.loader)

    def __iter__(self):
        for i, batch in enumerate(self.loader, 1):
            if self.epoch == self.crash_epoch and i == self.iteration:
                raise RuntimeError("simulated crash")
            yield batch


def make_trainer(cfg: ConfigNode, data_root: Path, save_dir: Path, init_seed: int,
                 crash: tuple[int, int] | None = None) -> LTRTrainer:
    """A trainer of the tiny model; ``init_seed`` sets the (to-be-overwritten on resume) initial state."""
    torch.manual_seed(init_seed)
    spec = get_script("ostrack")
    net = spec.build_model(cfg, training=True)
    optimizer, scheduler = get_optimizer_scheduler(net, cfg)
    train_loader, val_loader = build_dataloaders(cfg, 7, settings=make_settings(ROOT, data_root, save_dir))
    if crash is not None:
        train_loader = CrashingLoader(train_loader, *crash)
    settings = TrainSettings(script="ostrack", config_name="vit_tiny_synth", save_dir=save_dir,
                             checkpoint_prefix=spec.checkpoint_prefix, seed=7)
    return LTRTrainer(spec.actor_class()(net, cfg), train_loader, val_loader, optimizer, scheduler, settings, cfg)


@pytest.fixture(scope="module")
def uninterrupted(data_root: Path, tmp_path_factory: pytest.TempPathFactory) -> TrainSettings:
    """Two epochs in one go (drop path on, so the torch RNG matters)."""
    trainer = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.2"), data_root, tmp_path_factory.mktemp("full"), 0)
    trainer.train()
    return trainer.settings


def test_checkpoints_hold_plain_values(uninterrupted: TrainSettings) -> None:
    paths = sorted(p.name for p in uninterrupted.checkpoint_dir.iterdir())
    assert paths == ["OSTrack_ep0001.pth.tar", "OSTrack_ep0002.pth.tar"]
    state = safe_load(uninterrupted.checkpoint_path(2))
    assert state["epoch"] == 2 and state["net_type"] == "OSTrack" and state["script"] == "ostrack"
    assert state["config_name"] == "vit_tiny_synth" and state["cfg"]["TRAIN"]["EPOCH"] == 2
    assert {"torch", "numpy", "python"} <= set(state["rng"]) and isinstance(state["rng"]["numpy"][1], list)
    assert set(state["stats"]) == {"train", "val"} and math.isfinite(state["stats"]["val"]["Loss/total"])
    assert {"optimizer", "scheduler", "net"} <= set(state)
    assert uninterrupted.log_file.is_file() and "epoch 2 val" in uninterrupted.log_file.read_text()


def test_a_checkpoint_write_that_fails_midway_leaves_the_previous_file_whole(data_root: Path, tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    trainer = make_trainer(tiny_cfg(), data_root, tmp_path, 0)
    trainer.epoch = 1
    path = trainer.save_checkpoint()
    before = path.read_bytes()

    def dies_midway(obj: object, handle) -> None:
        handle.write(b"half a checkpoint")
        raise OSError("disk full")

    monkeypatch.setattr("lib.utils.io.torch.save", dies_midway)
    with pytest.raises(OSError, match="disk full"):
        trainer.save_checkpoint()
    trainer.epoch = 2
    with pytest.raises(OSError, match="disk full"):
        trainer.save_checkpoint()
    assert sorted(p.name for p in path.parent.iterdir()) == ["OSTrack_ep0001.pth.tar"]  # no .tmp, no ep0002
    assert path.read_bytes() == before


def test_resume_gives_identical_losses(uninterrupted: TrainSettings, data_root: Path, tmp_path: Path) -> None:
    cfg = tiny_cfg("TRAIN.DROP_PATH_RATE=0.2")
    with pytest.raises(RuntimeError, match="simulated crash"):
        make_trainer(cfg, data_root, tmp_path, 0, crash=(2, 2)).train()
    assert [r["epoch"] for r in read_loss_log(make_trainer(cfg, data_root, tmp_path, 0).settings.loss_file)] \
        == [1, 1, 1, 2]
    resumed = make_trainer(cfg, data_root, tmp_path, 123)
    resumed.train()
    expected = [(r["epoch"], r["iter"], r["Loss/total"]) for r in read_loss_log(uninterrupted.loss_file)]
    got = [(r["epoch"], r["iter"], r["Loss/total"]) for r in read_loss_log(resumed.settings.loss_file)]
    assert len(expected) == 6 and got == expected
    assert resumed.epoch == 2
    ours, theirs = safe_load(resumed.settings.checkpoint_path(2)), safe_load(uninterrupted.checkpoint_path(2))
    assert ours["net"].keys() == theirs["net"].keys()
    assert all(torch.equal(ours["net"][k], theirs["net"][k]) for k in ours["net"])  # the last step included
    moments = [(a[name], b[name]) for a, b in zip(ours["optimizer"]["state"].values(),
                                                  theirs["optimizer"]["state"].values()) for name in a]
    assert moments and all(torch.equal(x, y) if torch.is_tensor(x) else x == y for x, y in moments)
    assert ours["stats"] == theirs["stats"]


def test_a_partial_last_loss_line_is_dropped_and_a_broken_middle_one_named(tmp_path: Path) -> None:
    path = tmp_path / "run.losses.jsonl"
    log = LossLog(path, enabled=True)
    for epoch, it in [(1, 1), (1, 2), (2, 1)]:
        log.append({"epoch": epoch, "iter": it, "Loss/total": 1.0 / it})
    path.write_text(path.read_text() + '{"epoch": 2, "it')
    assert [(r["epoch"], r["iter"]) for r in read_loss_log(path)] == [(1, 1), (1, 2), (2, 1)]
    log.keep_until(1)
    assert path.read_text() == ('{"epoch": 1, "iter": 1, "Loss/total": 1.0}\n'
                                '{"epoch": 1, "iter": 2, "Loss/total": 0.5}\n')
    path.write_text('{"epoch": 1}\nnot json\n{"epoch": 2}\n')
    with pytest.raises(DataError, match=r"run.losses.jsonl:2: not a JSON record"):
        read_loss_log(path)
    path.write_text('{"iter": 1}\n')
    with pytest.raises(DataError, match=r":1: a loss record needs an integer 'epoch'"):
        log.keep_until(1)
    with pytest.raises(DataError, match="no loss log"):
        read_loss_log(tmp_path / "missing.jsonl")


def test_truncated_newest_checkpoint_is_skipped(uninterrupted: TrainSettings, data_root: Path, tmp_path: Path,
                                                caplog: pytest.LogCaptureFixture) -> None:
    folder = tmp_path / "checkpoints" / "train" / "ostrack" / "vit_tiny_synth"
    folder.mkdir(parents=True)
    for epoch in (1, 2):
        (folder / uninterrupted.checkpoint_path(epoch).name).write_bytes(
            uninterrupted.checkpoint_path(epoch).read_bytes())
    newest = folder / "OSTrack_ep0002.pth.tar"
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    trainer = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.2"), data_root, tmp_path, 0)
    with caplog.at_level(logging.WARNING, logger="lib.train"):
        assert trainer.load_latest_checkpoint() == 1
    assert "OSTrack_ep0002.pth.tar" in caplog.text and "truncated or corrupt" in caplog.text
    torch.save({"net": safe_load(uninterrupted.checkpoint_path(2))["net"]}, folder / "OSTrack_ep0003.pth.tar")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="lib.train"):
        assert trainer.load_latest_checkpoint() == 1  # weights alone (a pretrained export) are not resumed from
    assert "OSTrack_ep0003.pth.tar: not a training checkpoint (missing " in caplog.text and "optimizer" in caplog.text


def test_checkpoint_of_another_architecture_is_refused(uninterrupted: TrainSettings, data_root: Path,
                                                       tmp_path: Path) -> None:
    folder = tmp_path / "checkpoints" / "train" / "ostrack" / "vit_tiny_synth"
    folder.mkdir(parents=True)
    (folder / "OSTrack_ep0001.pth.tar").write_bytes(uninterrupted.checkpoint_path(1).read_bytes())
    trainer = make_trainer(tiny_cfg("MODEL.BACKBONE.EMBED_DIM=48"), data_root, tmp_path, 0)
    with pytest.raises(CheckpointError, match="OSTrack_ep0001.pth.tar.*does not fit"):
        trainer.load_latest_checkpoint()


def _copy_checkpoints(uninterrupted: TrainSettings, save_dir: Path) -> Path:
    folder = save_dir / "checkpoints" / "train" / "ostrack" / "vit_tiny_synth"
    folder.mkdir(parents=True)
    for epoch in (1, 2):
        (folder / uninterrupted.checkpoint_path(epoch).name).write_bytes(
            uninterrupted.checkpoint_path(epoch).read_bytes())
    return folder


def test_a_run_whose_checkpoints_all_fail_to_load_stops(uninterrupted: TrainSettings, data_root: Path,
                                                        tmp_path: Path) -> None:
    folder = _copy_checkpoints(uninterrupted, tmp_path)
    for path in folder.iterdir():
        path.write_bytes(path.read_bytes()[:100])
    trainer = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.2"), data_root, tmp_path, 0)
    log = uninterrupted.loss_file.read_text()
    trainer.settings.loss_file.parent.mkdir(parents=True)
    trainer.settings.loss_file.write_text(log)
    with pytest.raises(CheckpointError, match=r"OSTrack_ep0002\.pth\.tar: none of the 2 checkpoints of this run loads"):
        trainer.train()
    assert trainer.settings.loss_file.read_text() == log  # the log of the epochs trained is kept


def test_a_checkpoint_of_another_seed_or_settings_is_refused(uninterrupted: TrainSettings, data_root: Path,
                                                             tmp_path: Path) -> None:
    _copy_checkpoints(uninterrupted, tmp_path)
    other = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.1"), data_root, tmp_path, 0)
    with pytest.raises(CheckpointError, match=r"OSTrack_ep0002\.pth\.tar: saved with other settings "
                                              r"\(1 key differs, first TRAIN.DROP_PATH_RATE: 0.2, now 0.1\)"):
        other.load_latest_checkpoint()
    reseeded = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.2"), data_root, tmp_path, 0)
    reseeded.settings = dataclasses.replace(reseeded.settings, seed=8)
    with pytest.raises(CheckpointError, match="saved by a run with seed 7, not 8"):
        reseeded.load_latest_checkpoint()
    free = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.2", "TRAIN.PRINT_INTERVAL=3", "TRAIN.SAVE_INTERVAL=5"),
                        data_root, tmp_path, 0)
    assert free.load_latest_checkpoint() == 2  # these keys do not change what is trained


def test_resuming_with_another_number_of_processes_seeds_each_rank_afresh(uninterrupted: TrainSettings,
                                                                         data_root: Path, tmp_path: Path) -> None:
    _copy_checkpoints(uninterrupted, tmp_path)
    streams = []
    for rank in (0, 1):
        trainer = make_trainer(tiny_cfg("TRAIN.DROP_PATH_RATE=0.2"), data_root, tmp_path, 0)
        trainer.settings = dataclasses.replace(trainer.settings, rank=rank, world_size=2)
        assert trainer.load_latest_checkpoint() == 2  # saved by one process
        streams.append(torch.rand(4))
    torch.manual_seed(7 + 1 + RESEED_STRIDE * 2)
    assert not torch.equal(streams[0], streams[1]) and torch.equal(streams[1], torch.rand(4))


def test_amp_training_step(data_root: Path, tmp_path: Path) -> None:
    trainer = make_trainer(tiny_cfg("TRAIN.AMP=true"), data_root, tmp_path, 0)
    assert trainer.dtype == (torch.bfloat16 if cpu_has_bf16() else None)
    before = [p.detach().clone() for p in trainer.net.parameters()]
    stats = trainer.step(fixed_batch(), training=True, iteration=1)
    assert math.isfinite(stats["Loss/total"])
    assert any(not torch.equal(a, b) for a, b in zip(before, trainer.net.parameters()))


# ---------------------------------------------------------------- command line


def run_train(args: list[str], data_root: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, CMRTRACK_DATA_DIR=str(data_root))
    return subprocess.run([sys.executable, str(ROOT / "tracking" / "train.py"), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300, check=False)


def test_ddp_two_processes_on_cpu(data_root: Path, tmp_path: Path) -> None:
    options = [o for o in TINY if not o.startswith("TRAIN.EPOCH")]
    options += ["TRAIN.EPOCH=1", "DATA.TRAIN.SAMPLE_PER_EPOCH=16", "DATA.VAL.SAMPLE_PER_EPOCH=8"]
    result = run_train(["--script", "ostrack", "--config", "vit_tiny_synth", "--save_dir", str(tmp_path),
                        "--mode", "multiple", "--nproc_per_node", "2", "--cfg-options", *options], data_root)
    assert result.returncode == 0, result.stderr[-3000:]
    checkpoint = tmp_path / "checkpoints" / "train" / "ostrack" / "vit_tiny_synth" / "OSTrack_ep0001.pth.tar"
    state = safe_load(checkpoint)
    assert state["epoch"] == 1 and len(state["rng_ranks"]) == 2
    assert not any(key.startswith("module.") for key in state["net"])
    records = read_loss_log(tmp_path / "logs" / "ostrack-vit_tiny_synth.losses.jsonl")
    assert len(records) == 2  # 16 samples / (batch 4 x 2 processes), rank 0 only


def test_failing_workers_end_the_run_with_one_error_line(data_root: Path, tmp_path: Path) -> None:
    result = run_train(["--script", "ostrack", "--config", "vit_tiny_synth", "--save_dir", str(tmp_path),
                        "--mode", "multiple", "--nproc_per_node", "2", "--cfg-options", "TRAIN.NO_SUCH_KEY=1"],
                       data_root)
    assert result.returncode != 0
    assert "error: --cfg-options: unknown config key TRAIN.NO_SUCH_KEY" in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("error: distributed training failed")
    assert not (tmp_path / "checkpoints").exists()


def test_bad_nproc_is_one_line_error(data_root: Path, tmp_path: Path) -> None:
    result = run_train(["--script", "ostrack", "--config", "vit_tiny_synth", "--save_dir", str(tmp_path),
                        "--mode", "multiple", "--nproc_per_node", "0"], data_root)
    assert result.returncode == 2 and result.stderr.strip() == "error: --nproc_per_node must be at least 1, got 0"
