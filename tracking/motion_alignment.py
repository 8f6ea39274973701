"""Where a trained CMRTrack network's motion map peaks relative to the Gaussian target, on val batches.

    python tracking/motion_alignment.py cmrtrack vit_tiny_synth --checkpoint PATH [--cfg-options KEY=VALUE ...] \
        [--batches 8] [--seed 0] [--reliability [--temperatures 0.1,0.05]]

Prints the share of positive samples whose ``M_t`` peak is ``G``'s cell (``at_target``) or at most one cell away
(``within_one``), and the mean weighted responses ``s_f`` / ``s_b``, on the config's ``DATA.VAL`` samples (not
augmented; the same samples for every checkpoint with the same seed). ``--cfg-options`` must repeat the run's
settings (e.g. ``MODEL.CMR.MOTION_GRID=patch`` for a run recorded with it). ``--reliability`` adds a second line:
the spread of ``r_t`` and ``d_sm`` and the correlations of ``r_t`` and its inputs with the distance from ``M_t``'s
peak to ``G``'s (lib/test/analysis/reliability.py); ``--temperatures`` adds ``d_sm``'s at other soft-argmax
temperatures (the maps only: ``r_t`` stays the network's).
"""
import argparse
import itertools

import _init_paths  # noqa: F401

from lib.models.load_pretrained import load_pretrained
from lib.registry import get_script
from lib.test.analysis.alignment import alignment_summary, positive_outputs
from lib.test.analysis.reliability import reliability_summary, reliability_temperature
from lib.train.base_functions import build_dataloaders
from lib.utils.errors import ConfigError, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("script", help="a script whose network returns motion_map (cmrtrack)")
    parser.add_argument("config")
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--cfg-options", nargs="+", default=None, metavar="KEY=VALUE")
    parser.add_argument("--batches", type=int, default=8, help="val batches of TRAIN.BATCH_SIZE samples")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reliability", action="store_true", help="also what r_t and its inputs respond to")
    parser.add_argument("--temperatures", default="", help="comma-separated soft-argmax temperatures for d_sm")
    return parser.parse_args()


def parse_temperatures(text: str) -> list[float]:
    """``--temperatures`` as positive floats; ConfigError naming the option otherwise."""
    try:
        values = [float(item) for item in text.split(",") if item.strip()]
    except ValueError:
        raise ConfigError(f"--temperatures: expected comma-separated numbers, got {text!r}") from None
    if any(value <= 0 for value in values):
        raise ConfigError(f"--temperatures: every temperature must be positive, got {text!r}")
    return values


def main() -> int:
    args = parse_args()
    if args.batches < 1:
        raise ConfigError(f"--batches must be at least 1, got {args.batches}")
    temperatures = parse_temperatures(args.temperatures)
    spec = get_script(args.script)
    cfg = spec.load_config(args.config, args.cfg_options)
    network = spec.build_model(cfg, training=False)
    if not hasattr(network, "motion_encoder"):
        raise ConfigError(f"{args.script}: its network has no motion map (use cmrtrack)")
    load_pretrained(network, args.checkpoint, strict=True)
    _, val_loader = build_dataloaders(cfg, args.seed)
    outputs = list(positive_outputs(network, itertools.islice(val_loader, args.batches)))
    lines = [alignment_summary(outputs)]
    if args.reliability:
        lines.append(reliability_summary(outputs, reliability_temperature(network), temperatures))
    for result in lines:
        print(" ".join(f"samples {value:.0f}" if key == "samples" else f"{key} {value:.3f}"
                       for key, value in result.items()))
    return 0


if __name__ == "__main__":
    run_cli(main)
