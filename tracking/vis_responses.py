"""PNG panels of CMRTrack's intermediate responses (search crop, D_t, M_t, S_t, S_final) for chosen frames.

    python tracking/vis_responses.py cmrtrack vit_tiny_synth --dataset synth_ir_test --sequence synth_test_0000 \
        --frames 10,20 [--baseline ostrack:vit_tiny_synth] [--checkpoint PATH] [--save_dir DIR] [--out DIR]

Frame numbers are 1-based (as ``000010.jpg``). Checkpoints default to the trainer's ``TEST.EPOCH`` files under
``--save_dir``; ``--baseline_checkpoint`` names the baseline's. Panels go to
``<save_dir>/test/responses/<script>/<config>/<dataset>/<seq>_<frame>.png`` unless ``--out`` is given.
"""
import argparse
from pathlib import Path

import _init_paths  # noqa: F401

from lib.registry import get_script
from lib.test.analysis.responses import collect_responses, write_responses
from lib.test.evaluation.datasets import get_dataset
from lib.test.parameter import config_label
from lib.test.tracker.basetracker import BaseTracker
from lib.train.admin.environment import env_settings
from lib.utils.antiuav_io import check_sequence_name
from lib.utils.errors import ConfigError, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("script", help="a script whose network returns diff_map, motion_map, score_map_app")
    parser.add_argument("config")
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--sequence", required=True)
    parser.add_argument("--frames", required=True, help="comma-separated 1-based frame numbers, e.g. 10,20")
    parser.add_argument("--baseline", default=None, metavar="SCRIPT:CONFIG", help="also mark this tracker's centre")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--baseline_checkpoint", default=None)
    parser.add_argument("--save_dir", default=None)
    parser.add_argument("--dataset_root", default=None)
    parser.add_argument("--cfg-options", nargs="+", default=None, metavar="KEY=VALUE")
    parser.add_argument("--out", default=None)
    return parser.parse_args()


def parse_frames(text: str) -> list[int]:
    """``--frames`` as sorted distinct frame numbers; ConfigError naming the option otherwise."""
    try:
        frames = sorted({int(t) for t in text.split(",") if t.strip()})
    except ValueError as err:
        raise ConfigError(f"--frames: expected comma-separated frame numbers, got {text!r}") from err
    if not frames:
        raise ConfigError("--frames: no frame given")
    return frames


def make_tracker(script: str, config: str, checkpoint: str | None, save_dir: str | None,
                 cfg_options: list[str] | None = None) -> BaseTracker:
    """The test-time tracker of ``script`` with ``config``'s parameters on the CPU."""
    spec = get_script(script)
    params = spec.parameters_fn()(config, cfg_options=cfg_options, checkpoint=checkpoint, device="cpu",
                                  save_dir=save_dir)
    return spec.tracker_class()(params)


def main() -> int:
    args = parse_args()
    frames = parse_frames(args.frames)
    check_sequence_name(args.sequence, "--sequence")
    sequence = get_dataset(args.dataset, root=args.dataset_root, sequences=[args.sequence])[0]
    tracker = make_tracker(args.script, args.config, args.checkpoint, args.save_dir, args.cfg_options)
    baseline = None
    if args.baseline:
        script, sep, config = args.baseline.partition(":")
        if not sep:
            raise ConfigError(f"--baseline: expected SCRIPT:CONFIG, got {args.baseline!r}")
        baseline = make_tracker(script, config, args.baseline_checkpoint, args.save_dir)
    responses = collect_responses(sequence, tracker, frames, baseline)
    save_dir = Path(args.save_dir) if args.save_dir else env_settings().save_dir
    out = Path(args.out) if args.out else (save_dir / "test" / "responses" / args.script
                                           / config_label(args.config) / args.dataset)
    written = write_responses(responses, out, sequence.name, f"{args.script}:{args.config}")
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    run_cli(main)
