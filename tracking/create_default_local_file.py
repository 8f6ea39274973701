"""Write ``lib/train/admin/local.py`` with the workspace, data and output folders (OSTrack's convention)."""
import argparse

import _init_paths  # noqa: F401

from lib.registry import REPO_ROOT
from lib.train.admin.environment import make_settings, render_local_file
from lib.utils.errors import run_cli
from lib.utils.io import atomic_write_text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workspace_dir", default=".", help="repository / workspace folder")
    parser.add_argument("--data_dir", default="./data", help="folder holding Anti-UAV410/, Anti-UAV/, synth_ir/")
    parser.add_argument("--save_dir", default="./output", help="folder for checkpoints, logs and results")
    args = parser.parse_args()
    settings = make_settings(args.workspace_dir, args.data_dir, args.save_dir)
    target = REPO_ROOT / "lib" / "train" / "admin" / "local.py"
    atomic_write_text(target, render_local_file(settings))
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    run_cli(main)
