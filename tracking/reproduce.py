"""Run one of the paper's tables on the synthetic benchmark (see lib/study/reproduce.py and docs/results.md).

    python tracking/reproduce.py --study main|ablation|motion_baselines|erasing|params|search_factor|diagnosis
        [--seeds 0,1,2]
        [--epochs 24 --samples_per_epoch 2048 --eval_every 4] [--out output/study] [--tables_only]
        [--holdout data/synth_ir_holdout] [--rules no_window,window_on_appearance]
        [--large_val data/synth_ir_val40 --rules large_val] [--holdout_invert data/synth_ir_holdout_invert]
        [--jobs 2 --threads 1]

Generates the synthetic benchmark if needed, trains every missing (variant, seed) run, chooses its epoch on the
val split, scores the test split, writes ``docs/results/runs/<variant>__seed<k><budget suffix>.json`` and regenerates
``docs/results/<study>.md`` with its plot. ``--holdout DIR`` also tracks each run's chosen checkpoint on the
60-sequence held-out test split at DIR (generated with generator seed 1 if missing) and adds the scores to its JSON.
``--rules`` tracks each run's chosen checkpoint once more with each named test-time decoding rule (on val, test and,
with ``--holdout``, the held-out set) and adds a table of them, marking the rule the val split chooses. The rule
``large_val`` chooses the checkpoint on the 40-sequence val split at ``--large_val DIR`` (generated with generator
seed 2 if missing) instead of the 8 of the study's benchmark. ``--holdout_invert DIR`` tracks each run's chosen
checkpoint on the held-out sequences rendered with the ``invert`` crossover model (generated with generator seed 1
and ``--crossover invert`` if missing; docs/synthetic.md) and adds the scores under ``"holdout_invert"``.
``--jobs N`` trains N runs at once, each in its own process with 1/N of the cores as torch threads (on a 2-core CPU
two one-thread runs get more done than one two-thread run; docs/performance.md); their progress bars interleave.
"""
import argparse
import logging
from pathlib import Path

import _init_paths  # noqa: F401

from lib.registry import REPO_ROOT
from lib.study.cli import add_budget_arguments, budget_from_args
from lib.study.pipeline import BENCHMARK_FRAMES, BENCHMARK_SPLITS, STUDY_BENCHMARK_SEED, ensure_benchmark
from lib.study.records import DECODING_RULES, SPLIT_CROSSOVER, parse_rules, parse_seeds
from lib.study.reproduce import check_study_options, run_study
from lib.study.studies import STUDIES
from lib.study.tables import write_tables
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, run_cli

HOLDOUT_SPLITS = {"test": 60}
HOLDOUT_SEED = 1
LARGE_VAL_SPLITS = {"val": 40}
LARGE_VAL_SEED = 2


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", required=True, choices=sorted(STUDIES))
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated training seeds")
    add_budget_arguments(parser)
    parser.add_argument("--out", default=str(REPO_ROOT / "output" / "study"))
    parser.add_argument("--data", default=None, help="synthetic benchmark folder (default: env synth_ir_dir)")
    parser.add_argument("--threads", type=int, default=0, help="tracking worker processes")
    parser.add_argument("--jobs", type=int, default=1,
                        help="runs trained at once, each in its own process with the cores shared out")
    parser.add_argument("--variants", default="", help="comma-separated variant names (default: all of the study)")
    parser.add_argument("--tables_only", action="store_true", help="only regenerate the table from the records")
    parser.add_argument("--holdout", default=None,
                        help="held-out benchmark folder: also score every run's chosen checkpoint on its test split")
    parser.add_argument("--rules", default="",
                        help=f"comma-separated test-time decoding rules to score: {', '.join(DECODING_RULES)}")
    parser.add_argument("--large_val", default=None,
                        help="larger val benchmark folder for the rule large_val (epoch chosen on its val split)")
    parser.add_argument("--holdout_invert", default=None,
                        help="held-out benchmark with invert crossovers: also score every run's chosen checkpoint")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    budget = budget_from_args(args)
    if args.tables_only:
        print(write_tables(args.study, budget).read_text())
        return 0
    seeds = parse_seeds(args.seeds)
    if not seeds:
        raise ConfigError("--seeds needs a seed")
    rules = [rule for rule in parse_rules(args.rules, allow_default=False) if rule is not None]  # typing: no None
    needs_large_val = [rule.name for rule in rules if rule.epoch == "large_val"]
    if needs_large_val and not args.large_val:
        raise ConfigError(f"--rules {', '.join(needs_large_val)}: needs --large_val DIR (a larger val benchmark)")
    only = [v.strip() for v in args.variants.split(",") if v.strip()]
    check_study_options(args.study, only, args.jobs)
    data = Path(args.data).resolve() if args.data else env_settings().synth_ir_dir
    ensure_benchmark(data, BENCHMARK_SPLITS, BENCHMARK_FRAMES, seed=STUDY_BENCHMARK_SEED)
    holdout = Path(args.holdout).resolve() if args.holdout else None
    if holdout is not None:
        ensure_benchmark(holdout, HOLDOUT_SPLITS, BENCHMARK_FRAMES, seed=HOLDOUT_SEED)
    large_val = Path(args.large_val).resolve() if args.large_val else None
    if large_val is not None:
        ensure_benchmark(large_val, LARGE_VAL_SPLITS, BENCHMARK_FRAMES, seed=LARGE_VAL_SEED)
    holdout_invert = Path(args.holdout_invert).resolve() if args.holdout_invert else None
    if holdout_invert is not None:
        ensure_benchmark(holdout_invert, HOLDOUT_SPLITS, BENCHMARK_FRAMES, seed=HOLDOUT_SEED,
                         crossover=SPLIT_CROSSOVER["holdout_invert"])
    logging.getLogger("lib.study").info("study %s, seeds %s", args.study, seeds)
    tables = run_study(args.study, seeds, budget, data, Path(args.out).resolve(), args.threads,
                       only, holdout,
                       rules, large_val, holdout_invert, args.jobs)
    print(tables.read_text())
    return 0


if __name__ == "__main__":
    run_cli(main)
