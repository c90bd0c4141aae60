"""Build every FMU of pan-fmu into build/fmus/: ``python build_fmu.py [--force] [--out DIR]``.

The same as ``pan-fmu build``; see :mod:`pan_fmu.build`.
"""

import argparse
import sys

from pan_fmu.build import configure_build, run_build

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    configure_build(parser)
    sys.exit(run_build(parser.parse_args()))
