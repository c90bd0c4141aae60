"""The paper's Table II for this implementation: per-call cost and accuracy of every allocator.

``pan-fmu bench`` (and ``benchmarks/allocation.py``) times, in one run and on the same demands,
``pan`` (shipped and literal), ``pinv``, ``rpi``, ``direct``, ``qp`` and the raw solver calls the
baselines are built on (DAQP on (44), HiGHS on Bodson's LP), on two problem sets: the paper's
vessel B (55) with random faults, and random sizes up to 6 x 16. For each method it prints the
median and p99 per call, the ratio of the medians to PAN's, the share of attainable demands (per
the LP oracle :func:`~pan_fmu.allocation.direct.min_linf_lp`) solved exactly, and, on the
unattainable ones, the fraction of ``v`` achieved along ``v`` relative to direct allocation.
The paper's own figures (MATLAB R2010a, Core 2 Duo) stand beside ours.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version

import numpy as np
from scipy.optimize import linprog

from pan_fmu.allocation import EXACT_RTOL, make_allocator
from pan_fmu.allocation.direct import bodson_lp, min_linf_lp
from pan_fmu.allocation.qp import Q_WEIGHT, R_WEIGHT, qp44_matrices, unit_scale
from pan_fmu.compiled import COMPILED
from pan_fmu.extras import require
from pan_fmu.plants.vessel import B_VESSEL
from pan_fmu.tables import markdown_table

#: Table II of the paper, seconds per call (average of 4000 iterations)
PAPER_TABLE_II = {"pan": 0.5804e-3, "qp": 10.4e-3, "direct": 11.1e-3}
PAPER_MACHINE = "Intel Core 2 Duo, 64-bit Windows 7, MATLAB R2010a m-files"

#: (55), the supply vessel's control matrix
VESSEL_B = B_VESSEL

#: row label -> (allocator name, options)
METHODS: dict[str, tuple[str, dict]] = {
    "pan": ("pan", {}),
    "pan (literal)": ("pan", {"literal": True}),
    "pinv": ("pinv", {}),
    "rpi": ("rpi", {}),
    "direct (HiGHS)": ("direct", {}),
    "qp (DAQP)": ("qp", {}),
}
RAW = ("raw DAQP solve of (44)", "raw HiGHS solve (Bodson LP)")


@dataclass
class Problem:
    """One allocation problem: ``B``, box, effectiveness ``w`` and demands with their oracle."""

    B: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    w: np.ndarray
    demands: np.ndarray
    t: np.ndarray = field(default_factory=lambda: np.empty(0))  # oracle's least norm per demand
    a: np.ndarray = field(default_factory=lambda: np.empty(0))  # direct allocation's fraction


def _demands(Bf, lo, hi, directions, rng) -> np.ndarray:
    """Scale each direction to a random multiple (0.3 to 1.4) of its attainable limit."""
    out = []
    for d in directions:
        _, t, _ = min_linf_lp(Bf, d, lo, hi)
        out.append(d / t * rng.uniform(0.3, 1.4) if np.isfinite(t) and t > 0 else d)
    return np.array(out)


def vessel_problems(count: int, demands: int, rng: np.random.Generator) -> list[Problem]:
    """The vessel (55), |u| <= 1, with random faults: each thruster lost (p=0.15) or weakened."""
    problems = []
    for _ in range(count):
        w = np.where(rng.random(6) < 0.15, 0.0, rng.uniform(0.3, 1.0, 6))
        lo, hi = -np.ones(6), np.ones(6)
        V = _demands(VESSEL_B * w, lo, hi, rng.normal(size=(demands, 3)), rng)
        problems.append(Problem(VESSEL_B, lo, hi, w, V))
    return problems


def random_problems(count: int, demands: int, rng: np.random.Generator) -> list[Problem]:
    """Random B (n x m up to 6 x 16, a pair of equal columns in 1 of 3), boxes and w."""
    problems = []
    for _ in range(count):
        n = int(rng.integers(1, 7))
        m = int(rng.integers(n + 1, 17))
        B = rng.normal(size=(n, m))
        if rng.random() < 1 / 3:
            B[:, 1] = B[:, 0]
        lo, hi = -rng.uniform(0.2, 2.0, m), rng.uniform(0.2, 2.0, m)
        w = np.where(rng.random(m) < 0.1, 0.0, rng.uniform(0.3, 1.0, m))
        problems.append(Problem(B, lo, hi, w, _demands(B * w, lo, hi,
                                                       rng.normal(size=(demands, n)), rng)))
    return problems


def _oracle(problems: list[Problem]) -> None:
    for p in problems:
        Bf = p.B * p.w
        p.t = np.array([min_linf_lp(Bf, v, p.lo, p.hi)[1] for v in p.demands])
        p.a = np.array([bodson_lp(Bf, v, p.lo, p.hi)[1] for v in p.demands])


def _timed(call: Callable, args: Iterator) -> tuple[list[float], list]:
    times, outs = [], []
    clock = time.perf_counter_ns
    for a in args:
        t0 = clock()
        out = call(*a)
        times.append(clock() - t0)
        outs.append(out)
    return times, outs


def _raw_daqp(p: Problem):
    """The DAQP call of (44) alone, with H and f built beforehand (weights as ``qp``)."""
    daqp = require("daqp", "pan-fmu bench")
    H, G = qp44_matrices(p.B * p.w, Q_WEIGHT, R_WEIGHT, unit_scale(p.B))
    A = np.zeros((0, p.B.shape[1]))
    return _timed(daqp.solve, ((H, G @ v, A, p.hi, p.lo) for v in p.demands))[0]


def _raw_highs(p: Problem):
    """The HiGHS call of Bodson's LP alone, with its matrices built beforehand."""
    Bf = p.B * p.w
    m = Bf.shape[1]
    c = np.zeros(m + 1)
    c[m] = -1.0
    bounds = np.column_stack([np.append(p.lo, 0.0), np.append(p.hi, np.inf)])
    zero = np.zeros(Bf.shape[0])

    def solve(A_eq):
        return linprog(c, A_eq=A_eq, b_eq=zero, bounds=bounds, method="highs")

    return _timed(solve, ((np.column_stack([Bf, -v]),) for v in p.demands))[0]


@dataclass
class Row:
    """Per-call times (ns) and accuracy counters of one method over a problem set."""

    times: list[float] = field(default_factory=list)
    attainable: int = 0
    exact: int = 0
    unattainable: int = 0
    fraction: float = 0.0  # sum of (achieved fraction along v) / (direct's fraction)
    direction_kept: int = 0

    def score(self, p: Problem, results) -> None:
        for v, t, a, r in zip(p.demands, p.t, p.a, results, strict=True):
            err = np.max(np.abs(r.achieved - v))
            size = np.max(np.abs(v))
            if t <= 1.0:
                self.attainable += 1
                self.exact += bool(err <= EXACT_RTOL * size)
            elif np.isfinite(t) and a > 0:
                frac = float(r.achieved @ v / (v @ v))
                self.unattainable += 1
                self.fraction += frac / a
                self.direction_kept += bool(np.max(np.abs(r.achieved - frac * v)) <= 1e-6 * size)


def measure(problems: list[Problem], repeat: int = 1) -> dict[str, Row]:
    """Time every method and raw solver on ``problems``; return the rows by label."""
    _oracle(problems)
    rows = {label: Row() for label in (*METHODS, *RAW)}
    for p in problems:
        for label, (name, options) in METHODS.items():
            alloc = make_allocator(name, p.B, p.lo, p.hi, **options)
            alloc.allocate(p.demands[0], p.w)  # the factorisation for this w is cached now
            for _ in range(repeat):
                times, results = _timed(alloc.allocate, ((v, p.w) for v in p.demands))
                rows[label].times += times
            rows[label].score(p, results)
        for _ in range(repeat):
            rows[RAW[0]].times += _raw_daqp(p)
        rows[RAW[1]].times += _raw_highs(p)
    return rows


def cold_pan(problems: list[Problem]) -> list[float]:
    """PAN with a new ``w`` on every call (the RLS case: one factorisation per call)."""
    times = []
    for p in problems:
        alloc = make_allocator("pan", p.B, p.lo, p.hi, cache_size=1)
        ws = (p.w * (1.0 + 1e-9 * (i + 1)) for i in range(len(p.demands)))
        times += _timed(alloc.allocate, zip(p.demands, ws, strict=False))[0]
    return times


def format_table(title: str, rows: dict[str, Row], extra: dict[str, list[float]]) -> str:
    """Return the Markdown table of one problem set."""
    pan = float(np.median(rows["pan"].times))
    paper = {"pan": "pan", "direct (HiGHS)": "direct", "qp (DAQP)": "qp"}
    header = ["method", "median [us]", "p99 [us]", "median / PAN", "exact on attainable",
              "achieved / direct, direction kept (unattainable)", "paper, Table II [ms]"]
    cells = [_cells(label, row.times, pan, row, PAPER_TABLE_II.get(paper.get(label, "")))
             for label, row in rows.items()]
    cells += [_cells(label, times, pan, None, None) for label, times in extra.items()]
    return f"### {title}\n\n" + markdown_table(header, cells)


def _cells(label, times, pan, row, paper) -> list[str]:
    med, p99 = np.median(times) / 1e3, np.percentile(times, 99) / 1e3
    exact = acc = ""
    if row is not None and row.attainable:
        exact = f"{row.exact / row.attainable:.2%} ({row.attainable - row.exact} missed)"
    if row is not None and row.unattainable:
        acc = (f"{row.fraction / row.unattainable:.4f}, "
               f"{row.direction_kept / row.unattainable:.0%}")
    paper_s = f"{paper * 1e3:.4g}" if paper else ""
    return [label, f"{med:.1f}", f"{p99:.1f}", f"{med * 1e3 / pan:.2f}", exact, acc, paper_s]


def compile_times() -> list[tuple[float, float]]:
    """PAN's first call in a fresh process, (wall, CPU) seconds: compiling, then from the cache.

    The numba cache goes to a temporary ``NUMBA_CACHE_DIR``, so the first process compiles.
    """
    code = ("import time, numpy as np; from pan_fmu.allocation import make_allocator; "
            "a = make_allocator('pan', np.ones((1, 3)), -1.0, 1.0); "
            "t, c = time.perf_counter(), time.process_time(); a.allocate([2.5]); "
            "print(time.perf_counter() - t, time.process_time() - c)")
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            proc = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                  capture_output=True, text=True)
            wall, cpu = proc.stdout.split()[-2:]
            out.append((float(wall), float(cpu)))
    return out


def machine() -> str:
    """One line describing this machine and the software versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, NumPy {_version('numpy')}, SciPy "
            f"{_version('scipy')} (HiGHS), DAQP {_version('daqp')}, numba {_version('numba')}"
            f"{'' if COMPILED else ' (kernel uncompiled)'}")


def _version(dist: str) -> str:
    try:
        return version(dist)
    except PackageNotFoundError:
        return "absent"


def configure_bench(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pan-fmu bench``."""
    parser.add_argument("--faults", type=int, default=30,
                        help="random faults of the vessel problem set (default 30)")
    parser.add_argument("--sizes", type=int, default=30,
                        help="random problems of the random-size set (default 30)")
    parser.add_argument("--demands", type=int, default=60,
                        help="demands per fault / problem (default 60)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="timed passes over the demands (default 3)")
    parser.add_argument("--seed", type=int, default=2016, help="random seed (default 2016)")
    parser.add_argument("--no-compile-time", action="store_true",
                        help="skip measuring numba's first-call compile time (two subprocesses)")


def run_bench(args: argparse.Namespace) -> int:
    """Print the Table II benchmark; return 0.

    The table is DAQP's against the others: without DAQP (the ``qp`` extra) it is not printed.
    """
    require("daqp", "pan-fmu bench")
    for name in ("faults", "sizes", "demands", "repeat"):
        if getattr(args, name) < 1:
            print(f"pan-fmu bench: error: --{name} must be >= 1", file=sys.stderr)
            return 2
    rng = np.random.default_rng(args.seed)
    sets = {
        f"Vessel B (55), 3 x 6, {args.faults} random faults x {args.demands} demands":
            vessel_problems(args.faults, args.demands, rng),
        f"Random sizes up to 6 x 16, {args.sizes} problems x {args.demands} demands":
            random_problems(args.sizes, args.demands, rng),
    }
    print("## Table II, this implementation\n")
    print(f"Machine: {machine()}\n")
    print(f"Paper: {PAPER_MACHINE}\n")
    summary = []
    for title, problems in sets.items():
        rows = measure(problems, args.repeat)
        extra = {"pan, new w every call (factorisation per call)": cold_pan(problems)}
        print(format_table(title, rows, extra), "\n")
        pan = np.median(rows["pan"].times)
        summary.append(
            f"- {title.split(',')[0]}: PAN median / raw DAQP median = "
            f"{pan / np.median(rows[RAW[0]].times):.2f} (goal <= 1); direct (HiGHS) / PAN = "
            f"{np.median(rows['direct (HiGHS)'].times) / pan:.0f} (goal >= 50)")
    print("\n".join(summary))
    paper = PAPER_TABLE_II
    print(f"- Paper (Table II): direct / PAN = {paper['direct'] / paper['pan']:.1f}, "
          f"optimisation-based / PAN = {paper['qp'] / paper['pan']:.1f}")
    if not args.no_compile_time:
        (wall, cpu), (wall_c, cpu_c) = compile_times()
        print(f"\nnumba: PAN's first call in a fresh process {wall:.1f} s wall ({cpu:.1f} s CPU) "
              f"compiling; {wall_c:.2f} s wall ({cpu_c:.2f} s CPU) with the on-disk cache")
    return 0
