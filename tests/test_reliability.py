"""Reliability: the bad-input matrix of docs/reliability.md, killed runs, dying DDP workers, untrusted checkpoints.

Every row of the matrix runs a real command in a subprocess and checks the three promises: one line on stderr that
starts with ``error:`` and names the file, key or argument; a non-zero exit; nothing partial left in the output
folder. Rows that need a library-level check (training skips of broken frames, frame conversions, first-frame
absence) live beside the code they test; docs/reliability.md names those tests.
"""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest
import torch

from conftest import ROOT, TINY_MODEL_OPTIONS, write_tiny_dataset, write_tiny_sequence
from lib.registry import get_script
from lib.test.analysis.results_io import read_result_file
from lib.train.trainers.base_trainer import read_loss_log
from lib.utils.checkpoint import safe_load
from lib.utils.io import atomic_torch_save, atomic_write, atomic_write_text

CONFIG = "vit_tiny_synth"
TINY_TRAIN = [*TINY_MODEL_OPTIONS, "DATA.TRAIN.SAMPLE_PER_EPOCH=16", "TRAIN.DROP_PATH_RATE=0.1"]


def command(script: str, *args: str) -> list[str]:
    return [sys.executable, str(ROOT / "tracking" / script), *args]


def environment(data_dir: Path | None = None) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    if data_dir is not None:
        env["CMRTRACK_DATA_DIR"] = str(data_dir)
    return env


HANG_GUARD_S = 600.0  # only stops a hung child; generous so that a loaded machine does not fail a test


def run(cmd: list[str], data_dir: Path | None = None, timeout: float = HANG_GUARD_S) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, env=environment(data_dir), capture_output=True, text=True,
                          timeout=timeout, check=False)


def error_line(result: subprocess.CompletedProcess) -> str:
    """The last stderr line, checked to be an ``error:`` line with no traceback before it."""
    lines = result.stderr.strip().splitlines()
    assert lines, "no message on stderr"
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    assert lines[-1].startswith("error: "), result.stderr[-2000:]
    return lines[-1]


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A good tiny test set, training data where ``CMRTRACK_DATA_DIR=base`` finds it, and random
    ``vit_tiny_synth`` weights as a checkpoint."""
    base = tmp_path_factory.mktemp("reliability")
    data = write_tiny_dataset(base / "good", {"test": 2}, num_frames=8)
    write_tiny_dataset(base / "Anti-UAV410", {"train": 2, "val": 1})
    torch.manual_seed(0)
    spec = get_script("ostrack")
    net = spec.build_model(spec.load_config(CONFIG), training=False)
    checkpoint = base / "OSTrack_ep0001.pth.tar"
    atomic_torch_save(checkpoint, {"net": net.state_dict(), "epoch": 1})
    return {"data": data, "checkpoint": checkpoint, "base": base}


# ---------------------------------------------------------------- the bad-input matrix


@dataclass(frozen=True)
class Case:
    """One matrix row: ``prepare(tmp, world)`` returns the command; stderr's error line must contain ``expect``;
    ``untouched`` (relative to tmp) must not exist afterwards."""

    name: str
    prepare: Callable[[Path, dict[str, Path]], list[str]]
    expect: tuple[str, ...]
    untouched: str = "out"


def _test_py(tmp: Path, world: dict[str, Path], *extra: str, data: Path | None = None,
             checkpoint: Path | None = None, config: str = CONFIG) -> list[str]:
    """``tracking/test.py`` on the good data and checkpoint unless given; a later ``extra`` option wins."""
    return command("test.py", "ostrack", config, "--dataset", "antiuav410_test",
                   "--dataset_root", str(data or world["data"]), "--checkpoint", str(checkpoint or world["checkpoint"]),
                   "--save_dir", str(tmp / "out"), "--device", "cpu", *extra)


def _broken_labels(edit: Callable[[dict], object]) -> Callable[[Path, dict[str, Path]], list[str]]:
    """A dataset of two sequences where ``seq_001``'s label dict is replaced by ``edit(labels)`` (a str is
    written as-is)."""
    def prepare(tmp: Path, world: dict[str, Path]) -> list[str]:
        root = write_tiny_dataset(tmp / "data", {"test": 2}, num_frames=8)
        label_file = root / "test" / "seq_001" / "IR_label.json"
        edited = edit(json.loads(label_file.read_text()))
        label_file.write_text(edited if isinstance(edited, str) else json.dumps(edited))
        return _test_py(tmp, world, data=root)
    return prepare


def _set_box(value: list[float]) -> Callable[[dict], dict]:
    def edit(labels: dict) -> dict:
        labels["gt_rect"][0] = value
        return labels
    return edit


def _empty_root(tmp: Path, world: dict[str, Path]) -> list[str]:
    (tmp / "data" / "test").mkdir(parents=True)
    return _test_py(tmp, world, data=tmp / "data")


def _no_labels(tmp: Path, world: dict[str, Path]) -> list[str]:
    root = write_tiny_dataset(tmp / "data", {"test": 2}, num_frames=8)
    (root / "test" / "seq_000" / "IR_label.json").unlink()
    return _test_py(tmp, world, data=root)


def _experiment_yaml(tmp: Path, text: str) -> str:
    path = tmp / "bad.yaml"
    path.write_text(f"_BASE_: {ROOT / 'experiments' / 'ostrack' / (CONFIG + '.yaml')}\n{text}")
    return str(path)


def _other_architecture(tmp: Path, world: dict[str, Path]) -> list[str]:
    spec = get_script("ostrack")
    net = spec.build_model(spec.load_config(CONFIG, ["MODEL.BACKBONE.EMBED_DIM=48", "MODEL.BACKBONE.NUM_HEADS=4"]),
                           training=False)
    path = tmp / "other.pth.tar"
    atomic_torch_save(path, {"net": net.state_dict()})
    return _test_py(tmp, world, checkpoint=path)


def _truncated_checkpoint(tmp: Path, world: dict[str, Path]) -> list[str]:
    path = tmp / "truncated.pth.tar"
    path.write_bytes(world["checkpoint"].read_bytes()[:4096])
    return _test_py(tmp, world, checkpoint=path)


def _unsafe_checkpoint(tmp: Path, world: dict[str, Path]) -> list[str]:
    """A training checkpoint of the run being resumed that holds a callable (pretrained and tested files read such
    objects as inert placeholders, the trainer's own checkpoints refuse them)."""
    folder = tmp / "resume" / "checkpoints" / "train" / "ostrack" / CONFIG
    folder.mkdir(parents=True)
    torch.save({"net": {}, "hook": os.getcwd}, folder / "OSTrack_ep0001.pth.tar")
    return _train_py(tmp, *TINY_TRAIN, "TRAIN.EPOCH=2", save_dir=tmp / "resume")


def _generate_into_real_data(tmp: Path, world: dict[str, Path]) -> list[str]:
    """make_synthetic.py with ``--out`` at a folder of real sequences (no synth_config.json)."""
    shutil.copytree(world["data"], tmp / "real")
    return command("make_synthetic.py", "--out", str(tmp / "real"), "--splits", "test=1", "--frames", "3")


def _train_py(tmp: Path, *options: str, save_dir: Path | None = None, extra: tuple[str, ...] = ()) -> list[str]:
    args = ["--script", "ostrack", "--config", CONFIG, "--save_dir", str(save_dir or tmp / "out"), *extra]
    return command("train.py", *args, *(["--cfg-options", *options] if options else []))


def _blocked(tmp: Path) -> Path:
    """A path below a regular file, which no one can create."""
    (tmp / "file").write_text("x")
    return tmp / "file" / "out"


def _nan_results(tmp: Path, world: dict[str, Path]) -> list[str]:
    results = tmp / "results"
    results.mkdir()
    for seq in ("seq_000", "seq_001"):
        boxes = [[10.0, 10.0, 5.0, 5.0]] * 8
        (results / f"{seq}.txt").write_text(json.dumps({"res": boxes}))
    (results / "seq_001.txt").write_text(json.dumps({"res": [[10.0, 10.0, 5.0, 5.0]] * 7 + [[float("nan")] * 4]}))
    return command("analysis_results.py", "--dataset", "antiuav410_test", "--dataset_root", str(world["data"]),
                   "--results", f"mine={results}", "--report_dir", str(tmp / "out"))


CASES = [
    Case("dataset root missing", lambda t, w: _test_py(t, w, data=t / "nowhere"), ("nowhere", "not found")),
    Case("dataset root empty", _empty_root, ("holds no sequences",)),
    Case("sequence without labels", _no_labels, ("seq_000", "IR_label.json", "not found")),
    Case("malformed JSON", _broken_labels(lambda labels: '{"exist": [1, 1'), ("seq_001", "malformed JSON")),
    Case("exist and gt_rect lengths differ", _broken_labels(lambda labels: {**labels, "exist": labels["exist"][:-1]}),
         ("seq_001", "'exist' has 7 entries but 'gt_rect' has 8")),
    Case("labels shorter than the frames", _broken_labels(
        lambda labels: {"exist": labels["exist"][:-2], "gt_rect": labels["gt_rect"][:-2]}),
        ("seq_001", "cover 6 frames but the sequence has 8")),
    Case("negative box size", _broken_labels(_set_box([10.0, 10.0, -4.0, 5.0])), ("gt_rect[0]", "non-positive")),
    Case("NaN box", _broken_labels(_set_box([float("nan"), 10.0, 4.0, 5.0])), ("gt_rect[0]", "not finite")),
    Case("zero-size box", _broken_labels(_set_box([10.0, 10.0, 0.0, 5.0])), ("gt_rect[0]", "non-positive")),
    Case("sequence name with ..", lambda t, w: _test_py(t, w, "--sequence", "../seq_000"),
         ("--sequence", "../seq_000")),
    Case("unknown dataset name", lambda t, w: _test_py(t, w, "--dataset", "lasot_test"), ("lasot_test",)),
    Case("unknown config key (--cfg-options)", lambda t, w: _test_py(t, w, "--cfg-options", "TEST.NO_SUCH=1"),
         ("TEST.NO_SUCH",)),
    Case("unknown config key (yaml)", lambda t, w: _test_py(t, w, config=_experiment_yaml(t, "TRAIN:\n  LRR: 0.1\n")),
         ("bad.yaml", "TRAIN.LRR")),
    Case("wrong value type (--cfg-options)", lambda t, w: _train_py(t, "TRAIN.EPOCH=many"), ("TRAIN.EPOCH", "int")),
    Case("wrong value type (yaml)",
         lambda t, w: _test_py(t, w, config=_experiment_yaml(t, "TEST:\n  SEARCH_SIZE: big\n")),
         ("bad.yaml", "TEST.SEARCH_SIZE", "int")),
    Case("checkpoint of another architecture", _other_architecture,
         ("other.pth.tar", "backbone.cls_token", "(1, 1, 48)")),
    Case("truncated checkpoint", _truncated_checkpoint, ("truncated.pth.tar", "truncated or corrupt")),
    Case("checkpoint that needs unpickling", _unsafe_checkpoint,
         ("OSTrack_ep0001.pth.tar", "none of the 1 checkpoints"),
         f"resume/checkpoints/train/ostrack/{CONFIG}/OSTrack_ep0002.pth.tar"),
    Case("pretrained file missing", lambda t, w: _train_py(t, *TINY_TRAIN, f"MODEL.PRETRAIN_FILE={t / 'mae.pth'}"),
         ("mae.pth", "MODEL.PRETRAIN_FILE not found"), "out/checkpoints"),
    Case("--nproc_per_node above the devices", lambda t, w: _train_py(
        t, extra=("--mode", "multiple", "--nproc_per_node", str(len(os.sched_getaffinity(0)) + 1))),
        ("--nproc_per_node", "exceeds")),
    Case("training output not writable", lambda t, w: _train_py(t, *TINY_TRAIN, save_dir=_blocked(t)),
         ("file/out",), "file/out"),
    Case("tracking output not writable", lambda t, w: _test_py(t, w, "--save_dir", str(_blocked(t))),
         ("file/out",), "file/out"),
    Case("result file holding NaN", _nan_results, ("seq_001.txt", "NaN")),
    Case("generator: zero frames", lambda t, w: command("make_synthetic.py", "--out", str(t / "out"), "--frames", "0"),
         ("--frames",)),
    Case("generator: split name with ..", lambda t, w: command("make_synthetic.py", "--out", str(t / "out"),
                                                               "--splits", "../x=1", "--frames", "3"),
         ("--splits", "../x=1")),
    Case("generator: --out not a benchmark", _generate_into_real_data, ("not empty and holds no synth_config.json",),
         "real/test/synth_test_0000"),
    Case("demo: --budget not a number", lambda t, w: command("demo.py", "--budget", "nan", "--out", str(t / "out")),
         ("--budget must be a positive number, got nan",)),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_matrix(case: Case, world: dict[str, Path], tmp_path: Path) -> None:
    result = run(case.prepare(tmp_path, world), data_dir=world["base"])
    assert result.returncode != 0, result.stderr[-2000:]
    line = error_line(result)
    for fragment in case.expect:
        assert fragment in line, (fragment, line)
    assert not (tmp_path / case.untouched).exists()


def test_matrix_is_documented() -> None:
    doc = (ROOT / "docs" / "reliability.md").read_text()
    missing = [c.name for c in CASES if f"| {c.name} |" not in doc]
    assert len(CASES) >= 20 and not missing, missing


# ---------------------------------------------------------------- a broken frame while tracking


@pytest.mark.parametrize("damage", ["truncated", "missing"])
def test_broken_frame_fails_its_sequence_and_the_others_complete(world: dict[str, Path], tmp_path: Path,
                                                                 damage: str) -> None:
    root = write_tiny_dataset(tmp_path / "data", {"test": 3}, num_frames=8)
    frame = root / "test" / "seq_001" / "000005.jpg"
    if damage == "truncated":
        frame.write_bytes(frame.read_bytes()[: frame.stat().st_size // 2])
    else:
        frame.unlink()
    result = run(_test_py(tmp_path, world, data=root))
    assert result.returncode == 1
    assert "seq_001" in result.stderr and "000005.jpg" in result.stderr
    assert ("truncated JPEG" if damage == "truncated" else "cannot read image") in result.stderr
    folder = tmp_path / "out" / "test" / "tracking_results" / "ostrack" / CONFIG / "antiuav410_test"
    assert sorted(p.name for p in folder.glob("*.txt")) == [
        "seq_000.txt", "seq_000_time.txt", "seq_002.txt", "seq_002_time.txt"]


# ---------------------------------------------------------------- killed runs


def wait_for(predicate: Callable[[], bool], process: subprocess.Popen, timeout: float = HANG_GUARD_S) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert process.poll() is None, process.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def losses(save_dir: Path) -> list[tuple[int, int, float]]:
    records = read_loss_log(save_dir / "logs" / f"ostrack-{CONFIG}.losses.jsonl")
    return [(r["epoch"], r["iter"], r["Loss/total"]) for r in records]


def test_sigkilled_training_resumes_with_identical_losses(tmp_path: Path) -> None:
    data = tmp_path / "train_data"
    write_tiny_dataset(data / "Anti-UAV410", {"train": 2, "val": 1})
    options = [*TINY_TRAIN, "TRAIN.EPOCH=3", "TRAIN.SAVE_INTERVAL=1"]
    reference = run(_train_py(tmp_path, *options, save_dir=tmp_path / "reference"), data_dir=data)
    assert reference.returncode == 0, reference.stderr[-3000:]
    expected = losses(tmp_path / "reference")
    assert len(expected) == 12
    kill_after = random.Random(7).randint(5, 10)  # records logged before the kill: inside epoch 2 or 3
    killed = tmp_path / "killed"
    process = subprocess.Popen(_train_py(tmp_path, *options, save_dir=killed), cwd=ROOT, env=environment(data),
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    log = killed / "logs" / f"ostrack-{CONFIG}.losses.jsonl"
    wait_for(lambda: log.is_file() and log.read_text().count("\n") >= kill_after, process)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    checkpoints = killed / "checkpoints" / "train" / "ostrack" / CONFIG
    for checkpoint in checkpoints.glob("*.pth.tar"):  # a kill mid-save leaves a hidden .tmp, never a partial file
        safe_load(checkpoint)
    resumed = run(_train_py(tmp_path, *options, save_dir=killed), data_dir=data)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resumed from" in resumed.stderr
    assert losses(killed) == expected
    assert not list(checkpoints.glob(".*")), "the resumed run leaves no temporary files"


def test_atomic_write_leaves_no_partial_file_and_clears_leftovers(tmp_path: Path) -> None:
    target = tmp_path / "seq_a.txt"
    atomic_write_text(target, "old")

    def fail(handle) -> None:
        handle.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, fail)
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["seq_a.txt"]
    killed_writer = tmp_path / ".seq_a.txt.k1ll3d.tmp"  # what a SIGKILL mid-write leaves
    other = tmp_path / ".seq_ab.txt.k1ll3d.tmp"  # a different target's leftover is not touched
    killed_writer.write_text("half")
    other.write_text("half")
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert not killed_writer.exists() and other.exists()


def test_killed_tracking_run_restarts_and_completes(world: dict[str, Path], tmp_path: Path) -> None:
    root = tmp_path / "data"
    for k in range(3):
        write_tiny_sequence(root / "test" / f"seq_{k}", 40, seed=k)
    folder = tmp_path / "out" / "test" / "tracking_results" / "ostrack" / CONFIG / "antiuav410_test"
    process = subprocess.Popen(_test_py(tmp_path, world, data=root), cwd=ROOT, env=environment(),
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: (folder / "seq_0.txt").is_file(), process)  # the box file is written last: seq_0 is done
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    for result_file in folder.glob("seq_*.txt"):  # a kill mid-write leaves a hidden .tmp, never a partial file
        if not result_file.name.endswith("_time.txt"):
            assert len(read_result_file(result_file, num_frames=40).boxes) == 40
    restarted = run(_test_py(tmp_path, world, data=root))
    assert restarted.returncode == 0, restarted.stderr[-3000:]
    assert "seq_0: complete results found, skipped" in restarted.stderr
    for k in range(3):
        assert len(read_result_file(folder / f"seq_{k}.txt", num_frames=40).boxes) == 40
    assert not list(folder.glob(".*")), "the restarted run leaves no temporary files"


def _rank_pid(rank: int) -> int | None:
    """The pid of the training worker with ``LOCAL_RANK=rank`` (Linux /proc)."""
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes()
            environ = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"lib.train.run_training" in cmdline and f"LOCAL_RANK={rank}".encode() in environ:
            return int(proc.name)
    return None


@pytest.mark.skipif(not Path("/proc/self/environ").is_file(), reason="needs Linux /proc to find a worker")
def test_ddp_worker_death_ends_the_run_with_an_error(tmp_path: Path) -> None:
    data = tmp_path / "train_data"
    write_tiny_dataset(data / "Anti-UAV410", {"train": 2, "val": 1})
    save_dir = tmp_path / "ddp"
    cmd = _train_py(tmp_path, *TINY_TRAIN, "TRAIN.EPOCH=50", "DATA.VAL.SAMPLE_PER_EPOCH=8", save_dir=save_dir,
                    extra=("--mode", "multiple", "--nproc_per_node", "2"))
    process = subprocess.Popen(cmd, cwd=ROOT, env=environment(data), stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    log = save_dir / "logs" / f"ostrack-{CONFIG}.losses.jsonl"
    wait_for(lambda: log.is_file() and log.stat().st_size > 0, process)
    pid = _rank_pid(1)
    assert pid is not None
    os.kill(pid, signal.SIGKILL)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode != 0
    assert stderr.strip().splitlines()[-1].startswith("error: distributed training failed")
    assert _rank_pid(0) is None
