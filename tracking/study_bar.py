"""Check the study's bar (issue 6) from the committed run records: CMRTrack >= baseline + 5 AUC over >= 3 seeds,
above ``no_counterfactual``, both above the baseline, the baseline's val AUC at a plateau.

    python tracking/study_bar.py [--epochs 24 --eval_every 2] [--rules default,large_val,last_epoch]
        [--margin 5] [--min_seeds 3] [--tolerance 1]
    python tracking/study_bar.py --budgets 12x2048v2,24x2048v2,36x2048v2

Reads only ``docs/results/runs/*.json``, so it runs on a fresh clone. Prints the baseline's plateau gains per
setting (lib.study.studies.BAR_ROWS: the search factors and the fixes tried) and, per setting, checkpoint rule and
split, the paired ΔAUC of the three rows and the conditions that fail (lib/study/bar.py). The bar names the test
split; the held-out rows are shown beside.
With ``--budgets`` it prints instead, for every row of the bar, the last checkpoints' AUC per budget and the paired
gain over the budget before it: whether a larger budget still helps.
"""
import argparse

import _init_paths  # noqa: F401

from lib.study.bar import bar_table, budget_table
from lib.study.cli import add_budget_arguments, add_rules_argument, budget_from_args, parse_budget
from lib.study.records import parse_rules
from lib.study.studies import BAR_ROWS
from lib.utils.errors import ConfigError, run_cli


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_budget_arguments(parser)
    add_rules_argument(parser)
    parser.add_argument("--margin", type=float, default=5.0, help="AUC points CMRTrack must be above the baseline")
    parser.add_argument("--min_seeds", type=int, default=3, help="seeds the margin must be a mean over")
    parser.add_argument("--tolerance", type=float, default=1.0,
                        help="largest val AUC gain of the last third of the evaluations that counts as a plateau")
    parser.add_argument("--budgets", default="",
                        help="comma-separated budgets <epochs>x<samples>v<eval_every>, e.g. 24x2048v2,36x2048v2: "
                             "compare the rows' last checkpoints across them instead (the budget options, "
                             "--rules and the bar's thresholds are not used then)")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    if args.min_seeds < 1 or args.tolerance < 0 or args.margin < 0:
        raise ConfigError(f"--min_seeds must be >= 1, --tolerance and --margin >= 0, got {args.min_seeds}, "
                          f"{args.tolerance} and {args.margin}")
    if args.budgets:
        variants = {variant.name: variant for rows in BAR_ROWS.values() for variant in rows}
        budgets = [parse_budget(item.strip()) for item in args.budgets.split(",") if item.strip()]
        if len(set(budgets)) < len(budgets):
            raise ConfigError(f"--budgets: a budget is given more than once in {args.budgets!r}")
        print(budget_table(list(variants.values()), budgets))
        return 0
    rules = parse_rules(args.rules)
    budget = budget_from_args(args)
    print(bar_table(budget, rules, args.margin, args.min_seeds, args.tolerance))
    return 0


if __name__ == "__main__":
    run_cli(main)
