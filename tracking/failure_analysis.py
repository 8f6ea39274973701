"""Where do a study's trackers lose the target, and could a motion cue have seen it there?

    python tracking/failure_analysis.py --study search_factor --variants ostrack_sf6,cmrtrack_fbn_cg_sf6 \
        [--epochs 24 --eval_every 2] [--rules default] [--seeds 0,1,2] [--split test|holdout|holdout_invert] \
        [--data data/synth_ir] [--holdout data/synth_ir_holdout | data/synth_ir_holdout_invert] [--iou 0.5] \
        [--min_run 5] [--still_px 1.0] \
        [--fast_px 20] [--write FILE]

Reads the result files of each row's runs (under ``--out``, where ``tracking/reproduce.py`` tracked them; a fresh
clone does not have them), re-simulates the synthetic sequences to know, per frame, whether the target had just
reappeared, was outside the tracker's search region, was faint or inverted (crossover), moved fast, was still or
moving (lib/test/analysis/failures.py), and prints per row and condition the share of frames, the failure rate,
the share of all failed frames, the loss onsets per run and the losses' mean length, summed over the rows' runs.
"""
import argparse
from pathlib import Path

import _init_paths  # noqa: F401

from lib.registry import REPO_ROOT
from lib.study.cli import add_budget_arguments, add_rules_argument, budget_from_args
from lib.study.failures import benchmark_conditions, row_condition_counts
from lib.study.pipeline import check_crossover_model
from lib.study.records import SPLIT_CROSSOVER, parse_rules, parse_seeds
from lib.study.studies import STUDIES, get_study
from lib.test.analysis.failures import FAST_PX, conditions_table
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, run_cli
from lib.utils.io import atomic_write_text


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", required=True, choices=sorted(STUDIES))
    parser.add_argument("--variants", required=True, help="comma-separated rows, e.g. ostrack_sf6,cmrtrack_sf6")
    add_budget_arguments(parser)
    add_rules_argument(parser)
    parser.add_argument("--seeds", default="", help="comma-separated seeds (default: every recorded seed)")
    parser.add_argument("--split", choices=("test", "holdout", "holdout_invert"), default="test")
    parser.add_argument("--out", default=str(REPO_ROOT / "output" / "study"), help="the study's --out")
    parser.add_argument("--data", default=None, help="synthetic benchmark folder (default: env synth_ir_dir)")
    parser.add_argument("--holdout", default=None,
                        help="the held-out benchmark folder of --split holdout or holdout_invert")
    parser.add_argument("--iou", type=float, default=0.5, help="a frame fails below this IoU")
    parser.add_argument("--min_run", type=int, default=5, help="failed frames in a row that make a loss")
    parser.add_argument("--still_px", type=float, default=1.0, help="a target moving less than this is still")
    parser.add_argument("--fast_px", type=float, default=FAST_PX, help="a target moving at least this is fast")
    parser.add_argument("--write", default=None, help="also write the printed report to this markdown file")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    rows = {variant.name: variant for variant in get_study(args.study)}
    names = [name for name in args.variants.split(",") if name]
    unknown = [name for name in names if name not in rows]
    if unknown or not names:
        raise ConfigError(f"--variants: {', '.join(unknown) or 'none given'} not in study {args.study!r} "
                          f"({', '.join(rows)})")
    if args.min_run < 1 or not 0.0 < args.iou <= 1.0 or not 0.0 <= args.still_px < args.fast_px:
        raise ConfigError(f"--min_run must be >= 1, --iou in (0, 1], 0 <= --still_px < --fast_px; got "
                          f"{args.min_run}, {args.iou}, {args.still_px}, {args.fast_px}")
    if args.split != "test" and not args.holdout:
        raise ConfigError(f"--split {args.split}: needs --holdout DIR (the folder of that benchmark)")
    root = Path(args.holdout if args.split != "test" else args.data or env_settings().synth_ir_dir).resolve()
    check_crossover_model(root, SPLIT_CROSSOVER[args.split])
    conditions = benchmark_conditions(root)
    budget, seeds, out_root = budget_from_args(args), parse_seeds(args.seeds), Path(args.out).resolve()
    options = {"iou_threshold": args.iou, "min_run": args.min_run, "still_px": args.still_px,
               "fast_px": args.fast_px}
    sections = []
    for rule in parse_rules(args.rules):
        counts, runs, lines = {}, {}, []
        for name in names:
            used, counts[rows[name].label] = row_condition_counts(rows[name], budget, rule, args.split, conditions,
                                                                 root, out_root, seeds, **options)
            runs[rows[name].label] = len(used)
            lines.append(f"- {rows[name].label}: seeds {','.join(map(str, used))}")
        title = f"{'default decoding' if rule is None else rule.label}, {args.split}, {len(conditions)} sequences"
        sections.append(f"### {title}\n\n" + "\n".join(lines) + "\n\n" + conditions_table(counts, runs))
    report = "\n".join(sections)
    if args.write:
        atomic_write_text(args.write, report)
    print(report)
    return 0


if __name__ == "__main__":
    run_cli(main)
