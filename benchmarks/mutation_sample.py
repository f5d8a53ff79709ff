"""Print a seeded random sample of the mutants that mutmut has not checked yet, for
``mutmut run NAME...``: where a full run does not fit (the last mutants in mutmut's order are
the ones that the most tests cover), the killed share of a sample estimates theirs.

    mutmut run --max-children 2 $(python benchmarks/mutation_sample.py 150 --seed 0)
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutation_report import mutant_statuses  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", type=int, help="how many unchecked mutants to draw")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    unchecked = sorted(name for name, st in mutant_statuses().items() if st == "not checked")
    sample = random.Random(args.seed).sample(unchecked, min(args.n, len(unchecked)))
    print("\n".join(sorted(sample)))


if __name__ == "__main__":
    main()
