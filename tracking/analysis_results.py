"""Score tracker results on a dataset with the Anti-UAV410 protocol (AUC, P, P_norm, SA), per attribute and
against a baseline; print the tables and write ``performance.json``, ``report.md`` and PNG plots.

Example::

    python tracking/analysis_results.py --dataset antiuav410_test \\
        --trackers ostrack:vitb_256 cmrtrack:vitb_256 --baseline ostrack:vitb_256 \\
        --results SiamDT=published/SiamDT --sequence 02_6319_1500-2999
"""
import argparse
import logging
from pathlib import Path

import _init_paths  # noqa: F401

from lib.test.analysis.report import evaluate_trackers, write_report
from lib.test.analysis.results_io import parse_results, parse_tracker
from lib.test.evaluation.datasets import get_dataset
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, run_cli

LOG = logging.getLogger("analysis_results")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True, help="e.g. antiuav410_test, antiuav410_val, synth_ir_test")
    parser.add_argument("--trackers", nargs="*", default=[], metavar="SCRIPT:CONFIG",
                        help="trackers whose results are in <results_dir>/<script>/<config>/<dataset>/")
    parser.add_argument("--results", nargs="+", action="extend", default=[], metavar="NAME=DIR",
                        help="score any folder of result files under the name NAME")
    parser.add_argument("--baseline", default=None, help="tracker the deltas are taken against (default: first)")
    parser.add_argument("--report_dir", default=None,
                        help="output folder (default: <save_dir>/test/analysis/<dataset>/)")
    parser.add_argument("--allow-missing", dest="allow_missing", action="store_true",
                        help="leave out sequences whose result is missing, malformed or of the wrong length")
    parser.add_argument("--sequence", default=None, help="also plot the centre error over time of this sequence")
    parser.add_argument("--xyxy", action="store_true", help="result boxes are corners [x1, y1, x2, y2]")
    parser.add_argument("--save_dir", default=None,
                        help="the --save_dir of train.py/test.py (default: env_settings().save_dir)")
    parser.add_argument("--dataset_root", default=None, help="dataset root replacing the one in env_settings()")
    parser.add_argument("--att_dir", default=None, help="folder of <seq>.txt attribute files (annos/<split>/att)")
    return parser


def main() -> int:
    args = build_parser().parse_args()
    save_dir = Path(args.save_dir) if args.save_dir else env_settings().save_dir
    sources = ([parse_tracker(t, args.dataset, save_dir) for t in args.trackers]
               + [parse_results(r) for r in args.results])
    if not sources:
        raise ConfigError("give at least one tracker (--trackers SCRIPT:CONFIG or --results NAME=DIR)")
    baseline = args.baseline if args.baseline is not None else sources[0].name
    sequences = get_dataset(args.dataset, root=args.dataset_root)
    report = evaluate_trackers(sequences, sources, baseline=baseline, xyxy=args.xyxy,
                               allow_missing=args.allow_missing, att_dir=args.att_dir, dataset=args.dataset)
    for seq, reason in report.left_out.items():
        LOG.warning("left out %s: %s", seq, reason)
    report_dir = Path(args.report_dir) if args.report_dir else save_dir / "test" / "analysis" / args.dataset
    written = write_report(report, report_dir, args.sequence)
    print(report.to_markdown())
    print(f"wrote {len(written)} files to {report_dir}")
    return 0


if __name__ == "__main__":
    run_cli(main)
