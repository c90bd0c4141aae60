"""Co-simulated runs: one scenario with one allocator, or every allocator side by side.

Every run goes through the FMUs built by ``pan-fmu build`` (``build/fmus/``, gathered in the
scenario archives ``build/scalar.ssp`` and ``build/vessel.ssp``) and through our master
:func:`pan_fmu.cosim.simulate`, never around them; the settings of
:class:`pan_fmu.experiment.settings.RunSettings` are set on the system read from the archive.

* :func:`run_experiment` (``pan-fmu run``): ``result.csv`` (FMPy's CSV), ``report.md`` (the
  metrics of :mod:`pan_fmu.metrics`) and the scenario's figures.
* :func:`compare` (``pan-fmu compare``): every allocator on the same seed, the paper's figures
  side by side (scalar plant: Figures 8-11, without and with the excitation; vessel: Figures
  13-15) and one table of metrics.

The master runs Gauss-Seidel by default: it is the paper's discrete loop
``u(t_k) = allocator(controller(x(t_k)))`` with no extra delay (docs/closed-loop.md, "Timing
convention"); ``--algorithm jacobi`` gives libcosim's ordering, one step of delay per link.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
from fmpy.util import write_csv

from pan_fmu.experiment.plots import PAPER_FIGURES, write_figures
from pan_fmu.experiment.report import write_report
from pan_fmu.experiment.settings import ALLOCATORS, BUILD_DIR, RunSettings
from pan_fmu.extras import progress_bar


def simulate_run(settings: RunSettings, build_dir: str | Path = BUILD_DIR) -> np.ndarray:
    """Co-simulate one run through the scenario's FMUs and our master.

    Parameters
    ----------
    settings : RunSettings
        What to run.
    build_dir : str or Path, optional
        Where ``pan-fmu build`` left ``scalar.ssp`` and ``vessel.ssp``.

    Returns
    -------
    numpy.ndarray
        FMPy's result format, one row per communication point, every output of every FMU.

    Raises
    ------
    FileNotFoundError
        If the scenario's archive is missing (``pan-fmu build`` not run).
    ValueError
        If the archive or a parameter is invalid (from :func:`pan_fmu.cosim.simulate`).
    pan_fmu.cosim.CosimError
        If an FMU fails, or ends the run before its stop time (fmi2Discard: a report of part of
        a run would compare what it cannot); it carries the rows recorded until then.
    """
    from pan_fmu.cosim import CosimError, read_ssp, simulate
    from pan_fmu.cosim.archive import unpacked

    ssp = Path(build_dir) / f"{settings.scenario}.ssp"
    if not ssp.is_file():
        raise FileNotFoundError(f"{ssp} not found: run `pan-fmu build` first")
    with unpacked(ssp, prefix="pan_fmu_run_") as folder:
        system = read_ssp(ssp, folder).with_parameters(settings.parameters())
        result = simulate(system, stop_time=settings.model.stop_time,
                          algorithm=settings.algorithm)
    if result.status != "completed":
        raise CosimError(result.ended_by, result.ended_call, result.last_successful_time,
                         f"it ended the run before its stop time, {settings.model.stop_time:g} s",
                         result)
    return result


def run_metrics(result: np.ndarray, settings: RunSettings,
                twin: np.ndarray | None = None) -> dict[str, object]:
    """The metrics of one result (:func:`pan_fmu.metrics.summarize`); with its fault-free
    ``twin`` (:func:`fault_free`) also each fault's deviation from it."""
    from pan_fmu import metrics

    return dict(metrics.summarize(result, settings.model, twin))


#: label suffix of a run's fault-free twin (``results/pan-no-faults.csv``)
TWIN = "-no-faults"


def fault_free(settings: RunSettings) -> RunSettings | None:
    """The run's fault-free twin: same scenario, seed, reference and allocator, no faults.

    None when the run has no fault (it is its own twin).

    Examples
    --------
    >>> fault_free(RunSettings("scalar")).model.faults.times.size
    0
    >>> fault_free(RunSettings("scalar", faults=())) is None
    True
    """
    if settings.model.faults.times.size == 0:
        return None
    return dataclasses.replace(settings, faults=())


def with_twins(runs: Mapping[str, RunSettings]) -> dict[str, RunSettings]:
    """``runs`` and, after them, the fault-free twin of each run that has faults
    (label + :data:`TWIN`)."""
    twins = {label + TWIN: twin for label, settings in runs.items()
             if (twin := fault_free(settings)) is not None}
    return {**runs, **twins}


@contextlib.contextmanager
def every(seconds: float, action: Callable[[], object]) -> Iterator[None]:
    """Call ``action`` every ``seconds`` from a helper thread while the block runs."""
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(seconds):
            action()

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def _progress(total: int, desc: str):
    """A progress bar on stderr (none without tqdm)."""
    return progress_bar(total=total, desc=desc, unit="run", file=sys.stderr, dynamic_ncols=True,
                        bar_format="{desc}: {n_fmt}/{total_fmt} runs |{bar}| {elapsed} {postfix}")


def simulate_runs(runs: Mapping[str, RunSettings], build_dir: str | Path = BUILD_DIR,
                  desc: str = "co-simulating") -> dict[str, np.ndarray]:
    """Co-simulate several runs one after the other, with a progress bar.

    Parameters
    ----------
    runs : mapping of str to RunSettings
        Label -> settings.
    build_dir : str or Path, optional
        Where the scenario archives are.
    desc : str, optional
        Title of the progress bar.

    Returns
    -------
    dict of str to numpy.ndarray
        Label -> result, in the order of ``runs``.
    """
    results: dict[str, np.ndarray] = {}
    with _progress(len(runs), desc) as bar, every(1.0, bar.refresh):  # elapsed time ticks
        for label, settings in runs.items():
            bar.set_postfix_str(label)
            results[label] = simulate_run(settings, build_dir)
            bar.update()
    return results


METRICS_NOTE = (
    "Metrics (computed by `pan_fmu.metrics`, defined in docs/metrics.md): tracking IAE per axis; "
    "per fault k, its effect against the run's fault-free twin (same seed, reference and "
    "allocator, no faults; `*-no-faults.csv`): `deviation peak k` = max |y - y_twin| from the "
    "fault to the next one, `deviation iae k` its integral, `deviation back k (s)` the time until "
    "it is within the scenario's tolerance for good (0.05 scalar, 0.02 bis/rad vessel); "
    "`tracking peak k` / `tracking back k (s)` are |y - r| in the same window up to the next "
    "event (set-point approach included, not the fault's effect); `identified k (s)`: time "
    "until max |w_hat - w| is within tolerance, `actuator identified k (s)` until the faulty "
    "actuators' own estimates are; bound violations of u, estimation error of w, "
    "allocation error ||v - B W u|| (W the plant's true effectiveness, which nothing in the "
    "control chain reads)."
)


def run_experiment(settings: RunSettings, out: str | Path, build_dir: str | Path = BUILD_DIR,
                   dpi: int = 110) -> Path:
    """``pan-fmu run``: one co-simulation, its CSV, figures and report.

    Parameters
    ----------
    settings : RunSettings
        What to run.
    out : str or Path
        Output folder: ``result.csv`` (FMPy's CSV), ``result-no-faults.csv`` (the fault-free
        twin, when the run has faults), the PNG figures, ``report.md``.
    build_dir : str or Path, optional
        Where the scenario archives are.
    dpi : int, optional
        Resolution of the figures.

    Returns
    -------
    Path
        The report.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    label = settings.allocator
    results = simulate_runs(with_twins({label: settings}), build_dir,
                            desc=f"run {settings.scenario}")
    twin = results.pop(label + TWIN, None)
    write_csv(out / "result.csv", results[label])
    if twin is not None:
        write_csv(out / f"result{TWIN}.csv", twin)
    paths = write_figures(results, settings, out, dpi=dpi)
    metrics = {label: run_metrics(results[label], settings, twin)}
    return write_report(out / "report.md", f"{settings.scenario} scenario, {label}",
                        settings.describe(), metrics, paths, [METRICS_NOTE])


def comparison_runs(scenario: str, allocators: Sequence[str] = ALLOCATORS,
                    **options) -> dict[tuple[str, bool], RunSettings]:
    """The runs of ``pan-fmu compare``: every allocator, same seed, same options.

    The scalar scenario is run twice per allocator, without the excitation (Figures 8-9) and
    with it (Figures 10-11, "increasing PE degree"); the vessel once, with the scenario's
    excitation or the one given.

    Parameters
    ----------
    scenario : {"scalar", "vessel"}
    allocators : sequence of str, optional
        Default every allocator.
    **options
        Other fields of :class:`RunSettings` (excitation, seed, stop_time, algorithm).

    Returns
    -------
    dict
        (allocator, excitation on) -> settings.
    """
    if not allocators:
        raise ValueError("allocators: at least one allocator is needed")
    base = RunSettings(scenario, allocators[0], **options)
    on = base.model.excitation > 0
    if scenario == "scalar" and not on:
        raise ValueError("excitation must be > 0 for compare scalar (Figures 10-11 show it on)")
    variants = [(False, dataclasses.replace(base, excitation=0.0))] if scenario == "scalar" else []
    variants.append((on, base))
    return {(name, pe): dataclasses.replace(settings, allocator=name)
            for pe, settings in variants for name in allocators}


def _label(allocator: str, excitation_on: bool, scenario: str) -> str:
    return f"{allocator}-pe" if scenario == "scalar" and excitation_on else allocator


def compare(scenario: str, out: str | Path, allocators: Sequence[str] = ALLOCATORS,
            build_dir: str | Path = BUILD_DIR, dpi: int = 110, **options) -> Path:
    """``pan-fmu compare``: every allocator on the same seed, figures side by side, one table.

    Parameters
    ----------
    scenario : {"scalar", "vessel"}
    out : str or Path
        Output folder: ``results/<label>.csv`` (and ``results/<label>-no-faults.csv``, each
        run's fault-free twin), the paper's figures
        (``fig08_states.png``...), ``report.md`` with the table of metrics of every run.
    allocators : sequence of str, optional
        Default every allocator.
    build_dir : str or Path, optional
        Where the scenario archives are.
    dpi : int, optional
        Resolution of the figures.
    **options
        Other fields of :class:`RunSettings` (excitation, seed, stop_time, algorithm).

    Returns
    -------
    Path
        The report.
    """
    out = Path(out)
    runs = comparison_runs(scenario, allocators, **options)
    labelled = {_label(name, pe, scenario): settings for (name, pe), settings in runs.items()}
    results = simulate_runs(with_twins(labelled), build_dir, desc=f"compare {scenario}")
    (out / "results").mkdir(parents=True, exist_ok=True)
    for label, result in results.items():
        write_csv(out / "results" / f"{label}.csv", result)
    paths = [path for pe in dict.fromkeys(pe for _, pe in runs)
             for path in write_figures(
                 {name: results[_label(name, pe, scenario)] for name in allocators},
                 runs[allocators[0], pe], out, PAPER_FIGURES[scenario, pe], dpi)]
    metrics = {label: run_metrics(results[label], settings, results.get(label + TWIN))
               for label, settings in labelled.items()}
    shared = {k: v for k, v in next(iter(runs.values())).describe().items()
              if k not in ("allocator", "excitation")}
    shared["excitation"] = " and ".join(sorted({f"{s.model.excitation:g}" for s in runs.values()}))
    notes = [METRICS_NOTE]
    if scenario == "scalar":
        notes.append("Runs `<allocator>` have the excitation off (Figures 8-9), runs "
                     "`<allocator>-pe` have it on (Figures 10-11, the paper's \"increasing PE "
                     "degree\").")
    return write_report(out / "report.md", f"{scenario} scenario: {', '.join(allocators)}", shared,
                        metrics, paths, notes, label="run")
