"""How much would a perfect motion map give? A study row's runs tracked with the ground truth's Gaussian as ``M_t``.

    python tracking/motion_oracle.py --study search_factor --variant cmrtrack_fbn_cg_sf6 [--epochs 24 \
        --eval_every 2] [--seeds 0,1,2] [--split test|holdout] [--data data/synth_ir] \
        [--holdout data/synth_ir_holdout] [--modes visible,oracle] [--conditions] [--write FILE]

A diagnosis that reads the labels while tracking (lib/test/analysis/oracle.py): each run's val-chosen checkpoint
tracks the split with ``G_t`` in place of its motion map, in every labelled frame (``oracle``) or only where the
difference map shows the target (``visible``), and the AUC and P are printed beside the run's own (its record).
``--conditions`` adds tracking/failure_analysis.py's table per frame condition for the own and the modes' results
(summed over the seeds), whose "centred" column says how often the box centre found the target whatever its size.
Needs the runs' checkpoints under ``--out`` (a fresh clone does not have them); results are kept and reused.
"""
import argparse
from pathlib import Path

import _init_paths  # noqa: F401

from lib.registry import REPO_ROOT
from lib.study.cli import add_budget_arguments, budget_from_args
from lib.study.failures import benchmark_conditions
from lib.study.oracle import oracle_conditions, oracle_table
from lib.study.pipeline import check_crossover_model
from lib.study.records import SPLIT_CROSSOVER, parse_seeds
from lib.study.studies import STUDIES, get_study
from lib.test.analysis.failures import conditions_table
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, run_cli
from lib.utils.io import atomic_write_text


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", required=True, choices=sorted(STUDIES))
    parser.add_argument("--variant", required=True, help="a row of the study whose script is cmrtrack")
    add_budget_arguments(parser)
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    parser.add_argument("--split", choices=("test", "holdout"), default="test")
    parser.add_argument("--out", default=str(REPO_ROOT / "output" / "study"), help="the study's --out")
    parser.add_argument("--data", default=None, help="synthetic benchmark folder (default: env synth_ir_dir)")
    parser.add_argument("--holdout", default=None, help="the held-out benchmark folder of --split holdout")
    parser.add_argument("--modes", default="visible,oracle", help="comma-separated: visible, oracle")
    parser.add_argument("--conditions", action="store_true", help="also the table per frame condition")
    parser.add_argument("--write", default=None, help="also write the printed table to this markdown file")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    rows = {variant.name: variant for variant in get_study(args.study)}
    variant = rows.get(args.variant)
    if variant is None or variant.script != "cmrtrack":
        raise ConfigError(f"--variant: {args.variant!r} is not a cmrtrack row of study {args.study!r} "
                          f"({', '.join(name for name, row in rows.items() if row.script == 'cmrtrack')})")
    if args.split == "holdout" and not args.holdout:
        raise ConfigError("--split holdout: needs --holdout DIR (the folder of that benchmark)")
    root = Path(args.holdout if args.split == "holdout" else args.data or env_settings().synth_ir_dir).resolve()
    check_crossover_model(root, SPLIT_CROSSOVER[args.split])
    modes = [mode for mode in args.modes.split(",") if mode]
    budget, seeds, out_root = budget_from_args(args), parse_seeds(args.seeds), Path(args.out).resolve()
    conditions = benchmark_conditions(root)
    report = oracle_table(variant, budget, seeds, args.split, root, out_root, modes, conditions) + "\n"
    if args.conditions:
        counts = oracle_conditions(variant, budget, seeds, args.split, conditions, out_root, modes)
        report += "\n" + conditions_table(counts, {label: len(seeds) for label in counts})
    if args.write:
        atomic_write_text(args.write, report)
    print(report, end="")
    return 0


if __name__ == "__main__":
    run_cli(main)
