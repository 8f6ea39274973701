"""Does one seed's ranking of the study's variants on the test split hold on the held-out set?

    python tracking/study_agreement.py [--seed 0]

Reads the run records under docs/results/runs/ (those scored with ``reproduce.py --holdout``) and prints, per
variant, the test and held-out AUC of the seed's run, their correlation and the held-out band (docs/results.md).
"""
import argparse

import _init_paths  # noqa: F401

from lib.study.tables import seed_agreement
from lib.utils.errors import run_cli


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    print(seed_agreement(parser.parse_args().seed))
    return 0


if __name__ == "__main__":
    run_cli(main)
