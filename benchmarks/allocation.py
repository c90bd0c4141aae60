"""Table II of the paper for this implementation (a thin script over :mod:`pan_fmu.benchmark`).

Usage::

    python benchmarks/allocation.py                      # the full table (about a minute)
    python benchmarks/allocation.py --faults 2 --sizes 2 --demands 10 --repeat 1 --no-compile-time
"""

import argparse
import sys

from pan_fmu.benchmark import configure_bench, run_bench


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    configure_bench(parser)
    return run_bench(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
