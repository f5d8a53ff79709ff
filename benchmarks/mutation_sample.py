"""Print a seeded random sample of the mutants that mutmut has not checked yet, for
``mutmut run NAME...``: where a full run does not fit (the last mutants in mutmut's order are
the ones that the most tests cover), the killed share of a sample estimates theirs.

    mutmut run --max-children 2 $(python benchmarks/mutation_sample.py 150 --seed 0)
"""

from __future__ import annotations

import argparse
import random
import subprocess


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", type=int, help="how many unchecked mutants to draw")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    lines = subprocess.run(["mutmut", "results", "--all", "true"], capture_output=True,
                           text=True, check=True).stdout.splitlines()
    unchecked = sorted(line.strip().rsplit(": ", 1)[0] for line in lines
                       if line.strip().endswith(": not checked"))
    sample = random.Random(args.seed).sample(unchecked, min(args.n, len(unchecked)))
    print("\n".join(sorted(sample)))


if __name__ == "__main__":
    main()
