"""How far can a study's ΔAUC be trusted? Paired bootstrap intervals over the sequences and seeds of its runs.

    python tracking/study_bootstrap.py --study search_factor --variant cmrtrack_sf6 [--reference ostrack_sf6]
        [--epochs 24 --eval_every 2] [--rules default,large_val,last_epoch] [--seeds 0,1,2]
        [--holdout data/synth_ir_holdout] [--holdout_invert data/synth_ir_holdout_invert] [--resamples 10000]
        [--level 0.95] [--threshold 5] [--attribute TC|TC=0] [--oracle]

Reads the per-sequence AUCs of the study's runs from their records or, for records written before they held them,
from the result files (under ``--out``, where ``tracking/reproduce.py`` tracked them; a fresh clone does not have
them) after checking that those give the records' scores, and prints, per decoding rule
and split, the paired ΔAUC with bootstrap intervals (lib/study/bootstrap.py) and the share of sequence
resamples at or above ``--threshold`` points (the issue's bar is +5). With ``--oracle`` it prints instead the
best of the two rows per sequence against the best of two seeds of each row (``best_of_two_table``): whether the two
rows lose different sequences or only as two seeds of one row do.
"""
import argparse
from pathlib import Path

import _init_paths  # noqa: F401

from lib.registry import REPO_ROOT
from lib.study.bootstrap import bootstrap_table, best_of_two_table, parse_attribute
from lib.study.cli import add_budget_arguments, add_rules_argument, budget_from_args
from lib.study.pipeline import check_crossover_model
from lib.study.records import SPLIT_CROSSOVER, parse_rules, parse_seeds
from lib.study.studies import STUDIES, get_study
from lib.study.tables import reference_variant
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", required=True, choices=sorted(STUDIES))
    parser.add_argument("--variant", required=True, help="the row to compare, e.g. cmrtrack_sf6")
    parser.add_argument("--reference", default=None, help="the row it is compared with (default: the study's)")
    add_budget_arguments(parser)
    add_rules_argument(parser)
    parser.add_argument("--seeds", default="", help="comma-separated seeds (default: every seed both rows have)")
    parser.add_argument("--out", default=str(REPO_ROOT / "output" / "study"), help="the study's --out")
    parser.add_argument("--data", default=None, help="synthetic benchmark folder (default: env synth_ir_dir)")
    parser.add_argument("--holdout", default=None, help="held-out benchmark folder: also bootstrap its scores")
    parser.add_argument("--holdout_invert", default=None,
                        help="the held-out sequences with invert crossovers (reproduce.py --holdout_invert): also "
                             "bootstrap their scores")
    parser.add_argument("--resamples", type=int, default=10000)
    parser.add_argument("--level", type=float, default=0.95, help="coverage of the intervals")
    parser.add_argument("--attribute", default="",
                        help="only the sequences with this flag (TC) or without it (TC=0); default: all")
    parser.add_argument("--threshold", type=float, default=5.0,
                        help="report the share of sequence resamples >= this ΔAUC")
    parser.add_argument("--oracle", action="store_true",
                        help="print the best of the two rows per sequence against the best of two seeds of each row "
                             "instead of the bootstrap (needs two seeds)")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    variants = {variant.name: variant for variant in get_study(args.study)}
    reference_name = args.reference or reference_variant(args.study).name
    for option, name in (("--variant", args.variant), ("--reference", reference_name)):
        if name not in variants:
            raise ConfigError(f"{option}: {name!r} not in study {args.study!r} ({', '.join(variants)})")
    if args.resamples < 1 or not 0.0 < args.level < 1.0:
        raise ConfigError(f"--resamples must be >= 1 and --level in (0, 1), got {args.resamples} and {args.level}")
    rules = parse_rules(args.rules)
    attribute = parse_attribute(args.attribute)
    seeds = parse_seeds(args.seeds)
    roots = {"test": Path(args.data).resolve() if args.data else env_settings().synth_ir_dir}
    if args.holdout:
        roots["holdout"] = Path(args.holdout).resolve()
    if args.holdout_invert:
        roots["holdout_invert"] = Path(args.holdout_invert).resolve()
    for split, root in roots.items():
        check_crossover_model(root, SPLIT_CROSSOVER[split])
    budget = budget_from_args(args)
    pair = (variants[args.variant], variants[reference_name], budget, rules, roots, Path(args.out).resolve(), seeds)
    if args.oracle:
        print(best_of_two_table(*pair, attribute=attribute))
    else:
        print(bootstrap_table(*pair, args.resamples, args.level, args.threshold, attribute))
    return 0


if __name__ == "__main__":
    run_cli(main)
