"""The ``pan-fmu run`` and ``pan-fmu compare`` commands: arguments, checks, exit statuses.

Each command parses its options into :class:`pan_fmu.experiment.settings.RunSettings`, runs
:func:`pan_fmu.experiment.runs.run_experiment` or :func:`pan_fmu.experiment.runs.compare`, and
ends with a status: 0 done, 1 a run failed (the rows recorded until then are written), 2 a bad
argument (one line naming it), 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from fmpy.util import write_csv

from pan_fmu.adaptation.estimation import BIAS_FRAMES, ESTIMATORS
from pan_fmu.campaign.sampling import Fault
from pan_fmu.experiment.runs import compare, run_experiment
from pan_fmu.experiment.settings import ALLOCATORS, BUILD_DIR, MAX_DPI, RunSettings
from pan_fmu.fmi.integer import INT_MAX
from pan_fmu.loop import ALGORITHMS
from pan_fmu.scenarios import SCENARIOS


def number_of(kind: type, low: float, strict: bool,
            high: float = math.inf) -> Callable[[str], float | int]:
    """An argparse type: a finite ``kind`` above ``low`` (strictly or not), at most ``high``."""
    relation = ">" if strict else ">="
    below = f" and <= {high:.12g}" if high < math.inf else ""

    def parse(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not of type {kind.__name__}") from None
        if (not math.isfinite(value) or (value <= low if strict else value < low)
                or value > high):
            raise argparse.ArgumentTypeError(
                f"{text!r} must be finite and {relation} {low:g}{below}")
        return value

    parse.__name__ = kind.__name__
    return parse


def out_folder(text: str) -> Path:
    """An argparse type: an output folder, refused at once if it (or a parent) is a file."""
    path = Path(text)
    for place in (path, *path.parents):
        if place.exists():
            if not place.is_dir():
                raise argparse.ArgumentTypeError(f"{text!r}: {place} is a file, not a folder")
            break
    return path


def _fault_token(text: str) -> Fault:
    """An argparse type: ``ACTUATOR:KIND:VALUE@TIME`` (:meth:`Fault.from_token`)."""
    try:
        return Fault.from_token(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _reference_token(text: str) -> tuple[str, float]:
    """An argparse type: ``KEY=VALUE``, the campaign's ``reference`` column."""
    key, _, value = text.partition("=")
    try:
        return key.strip(), float(value)  # no "=": value "" is no number either
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not of the form KEY=VALUE") from None


def _defaults(name: str, unit: str = "") -> str:
    """The default of a scenario field in each scenario, for a help text."""
    return ", ".join(f"{key} {getattr(cls(), name):g}{unit}" for key, cls in SCENARIOS.items())


def _add_common(parser: argparse.ArgumentParser) -> None:
    """Options that run and compare share."""
    parser.add_argument("scenario", choices=tuple(SCENARIOS),
                        help="the paper's example 4.1 (scalar) or 4.2 (vessel)")
    parser.add_argument("--excitation", type=number_of(float, 0.0, False, 1.0), metavar="A",
                        help="amplitude of the allocator's null-space excitation, a fraction "
                             "of each actuator's half-range in [0, 1] (0: off); "
                             f"default the scenario's ({_defaults('excitation')})")
    parser.add_argument("--seed", type=number_of(int, 0, False, INT_MAX), default=0, metavar="N",
                        help="seed of the ocean current's noise (vessel), an FMI Integer: 0 to "
                             f"{INT_MAX}; default 0")
    parser.add_argument("--stop-time", type=number_of(float, 0.0, True), metavar="T",
                        help="end of the run in s, rounded to whole steps; default the "
                             f"scenario's ({_defaults('stop_time', ' s')})")
    parser.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel",
                        help="the master's ordering: gauss-seidel (the paper's loop, default) "
                             "or jacobi (libcosim's, one step of delay per link)")
    parser.add_argument("--no-adapt", action="store_true",
                        help="switch the RLS estimation off (the allocator assumes W = I)")
    parser.add_argument("--estimator", choices=ESTIMATORS, default="paper",
                        help="the allocator's estimator: paper (RLS of w, default) or stuck "
                             "(also finds stuck actuators and their positions)")
    parser.add_argument("--bias-frame", choices=BIAS_FRAMES, default="body",
                        help="the frame of the estimator's bias (vessel's current): body (the "
                             "paper's, default) or earth (turned by the measured heading)")
    parser.add_argument("--fault", type=_fault_token, action="append", dest="faults",
                        metavar="ACTUATOR:KIND:VALUE@TIME",
                        help="a fault of the plant from TIME s on, repeatable; replaces the "
                             "scenario's faults. KIND effectiveness: the remaining "
                             "effectiveness w becomes VALUE in [0, 1] (0: lost); "
                             "stuck: the actuator applies VALUE (within its bounds); "
                             "e.g. 2:effectiveness:0@61.3 (the tokens of a campaign's report)")
    parser.add_argument("--no-faults", action="store_true",
                        help="a fault-free plant: drop the scenario's faults (what a campaign's "
                             "report writes for a case drawn with no fault)")
    parser.add_argument("--reference", type=_reference_token, action="append", default=[],
                        metavar="KEY=VALUE",
                        help="reference override, repeatable: scalar amplitude, period (s); "
                             "vessel x, y, psi (final set-point, bis length and rad)")
    add_output_options(parser)


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """Where the scenario archives are and how the figures are saved."""
    parser.add_argument("--build-dir", type=Path, default=BUILD_DIR, metavar="DIR",
                        help="where `pan-fmu build` put scalar.ssp and vessel.ssp "
                             f"(default {BUILD_DIR})")
    parser.add_argument("--dpi", type=number_of(int, 20, False, MAX_DPI), default=110,
                        help=f"resolution of the PNG figures, 20 to {MAX_DPI} (default 110)")


def configure_run(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pan-fmu run``."""
    parser.description = ("Co-simulate one scenario with one allocator through the FMUs and "
                          "our master; write result.csv, report.md and the figures to --out.")
    _add_common(parser)
    parser.add_argument("--allocator", choices=ALLOCATORS, default="pan",
                        help="allocation method of the allocator FMU (default pan)")
    parser.add_argument("--out", type=out_folder, metavar="DIR",
                        help="output folder (default out/<scenario>-<allocator>)")


def configure_compare(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``pan-fmu compare``."""
    parser.description = (
        "Co-simulate one scenario with every allocator on the same seed; write the paper's "
        "figures side by side (scalar: Figures 8-11, without and with the excitation; vessel: "
        "Figures 13-15), the CSV of every run and one table of metrics to --out.")
    _add_common(parser)
    parser.add_argument("--allocators", type=subset_of(ALLOCATORS), default=ALLOCATORS,
                        metavar="LIST", help="comma-separated subset of "
                                             f"{','.join(ALLOCATORS)} (default all)")
    parser.add_argument("--out", type=out_folder, metavar="DIR",
                        help="output folder (default out/<scenario>)")


def subset_of(choices: Sequence[str]) -> Callable[[str], tuple[str, ...]]:
    """An argparse type: a comma-separated, non-empty subset of ``choices``, in given order."""

    def parse(text: str) -> tuple[str, ...]:
        names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
        if not names or any(n not in choices for n in names):
            raise argparse.ArgumentTypeError(
                f"{text!r}: choose from {', '.join(choices)}, comma-separated")
        return names

    parse.__name__ = "list"
    return parse


def _options(args: argparse.Namespace) -> dict[str, object]:
    """The :class:`RunSettings` fields that run and compare share, from their options."""
    if args.no_faults and args.faults:
        raise ValueError("--no-faults and --fault exclude each other")
    faults = () if args.no_faults else None if args.faults is None else tuple(args.faults)
    return {"excitation": args.excitation, "seed": args.seed, "stop_time": args.stop_time,
            "algorithm": args.algorithm, "adaptive": not args.no_adapt,
            "estimator": args.estimator, "bias_frame": args.bias_frame, "faults": faults,
            "reference": tuple(args.reference)}


def fail(command: str, error: Exception, status: int) -> int:
    message = " ".join(str(error).split())  # one line, whatever the FMU logged
    print(f"pan-fmu {command}: error: {message}", file=sys.stderr)
    return status


@contextlib.contextmanager
def _noting_interrupts() -> Iterator[threading.Event]:
    """Note Ctrl-C before it interrupts, while the block runs.

    An interrupt that lands in an FMU's own Python code (PythonFMU runs the slave in this
    interpreter) comes back as a failing FMI call, a CosimError; the note tells the two apart.
    """
    noted = threading.Event()

    def note(signum, frame):
        noted.set()
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, note) if main else None
    try:
        yield noted
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def guarded(command: str, work: Callable[[], Path], partial: Path | None = None) -> int:
    """Run ``work``; a bad value or a failing FMU ends in one line on stderr, not a traceback.

    Exit status 2 for a wrong value, 1 for a missing build or a failing FMU (whose rows
    recorded until the failure are written to ``partial``); Ctrl-C raises KeyboardInterrupt
    (``pan-fmu`` ends it with status 130), even when it lands inside an FMU.
    """
    from pan_fmu.cosim import CosimError

    try:
        with _noting_interrupts() as interrupted:
            report = work()
    except CosimError as error:
        if partial is not None and len(error.result):
            partial.parent.mkdir(parents=True, exist_ok=True)
            write_csv(partial, error.result)
            print(f"pan-fmu {command}: rows recorded until the failure: {partial}",
                  file=sys.stderr)
        if interrupted.is_set():
            raise KeyboardInterrupt from error
        return fail(command, error, 1)
    except FileNotFoundError as error:
        return fail(command, error, 1)
    except ValueError as error:
        return fail(command, error, 2)
    print(report.read_text(encoding="utf-8"))
    print(f"pan-fmu {command}: wrote {report.parent}/ (report: {report})", file=sys.stderr)
    return 0


def run_run(args: argparse.Namespace) -> int:
    """``pan-fmu run``: see :func:`run_experiment`."""
    out = args.out or Path("out") / f"{args.scenario}-{args.allocator}"

    def work() -> Path:
        settings = RunSettings(args.scenario, args.allocator, **_options(args))
        return run_experiment(settings, out, args.build_dir, args.dpi)

    return guarded("run", work, out / "result.csv")


def run_compare(args: argparse.Namespace) -> int:
    """``pan-fmu compare``: see :func:`compare`."""
    out = args.out or Path("out") / args.scenario
    return guarded("compare", lambda: compare(args.scenario, out, args.allocators,
                                               args.build_dir, args.dpi, **_options(args)))
