"""Train a tracker: ``python tracking/train.py --script ostrack --config vit_tiny_synth --save_dir output``.

``--mode single`` trains in this process; ``--mode multiple --nproc_per_node N`` runs N DistributedDataParallel
processes through ``python -m torch.distributed.run --standalone`` (gloo on CPU, at most one process per
usable core; nccl on CUDA, at most one process per GPU). If a worker fails, torchrun stops all of them and this
command exits with torchrun's status after a one-line error. Training resumes from the newest complete checkpoint in
``<save_dir>/checkpoints/train/<script>/<config>/``.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys

import _init_paths  # noqa: F401  (puts the repository root on sys.path)
import torch

from lib.registry import REPO_ROOT, get_script
from lib.train import run_training
from lib.utils.errors import ConfigError, fail, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    run_training.add_training_arguments(parser)
    parser.add_argument("--mode", choices=("single", "multiple"), default="single")
    parser.add_argument("--nproc_per_node", type=int, default=1, help="processes for --mode multiple")
    return parser.parse_args()


def check_nproc(nproc: int) -> None:
    """At least one process; on CUDA no more processes than GPUs, on the CPU no more than usable cores."""
    if nproc < 1:
        raise ConfigError(f"--nproc_per_node must be at least 1, got {nproc}")
    if torch.cuda.is_available():
        devices, kind = torch.cuda.device_count(), "GPU(s)"
    else:
        devices, kind = len(os.sched_getaffinity(0)), "CPU core(s)"
    if nproc > devices:
        raise ConfigError(f"--nproc_per_node {nproc} exceeds the {devices} available {kind}")


def worker_arguments(args: argparse.Namespace) -> list[str]:
    """The command-line arguments of :mod:`lib.train.run_training` for ``args``."""
    request = run_training.request_from_args(args)
    argv = ["--script", request.script, "--config", request.config, "--save_dir", str(request.save_dir),
            "--seed", str(request.seed)]
    if request.cfg_options:
        argv += ["--cfg-options", *request.cfg_options]
    if request.find_unused_parameters:
        argv.append("--find-unused-parameters")
    return argv


def launch_multiple(args: argparse.Namespace) -> int:
    """Run the workers under torchrun from the repository root; return torchrun's exit status."""
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={args.nproc_per_node}",
           "-m", "lib.train.run_training", *worker_arguments(args)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    return subprocess.run(cmd, cwd=REPO_ROOT, env=env, check=False).returncode


def main() -> int:
    args = parse_args()
    get_script(args.script)
    if args.mode == "single":
        return run_training.main(worker_arguments(args))
    check_nproc(args.nproc_per_node)
    code = launch_multiple(args)
    if code != 0:
        fail(f"distributed training failed: torchrun exited with status {code} (a worker failed or was killed; "
             "its message is above)", code=code)
    return 0


if __name__ == "__main__":
    run_cli(main)
