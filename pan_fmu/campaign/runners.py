"""The run functions of a campaign: one :class:`RunSpec` to its metrics.

A run is the scenario of :mod:`pan_fmu.scenarios` with the run's faults, current seed,
reference, allocator and estimator switches (:func:`scenario_of`), simulated, then measured by
:mod:`pan_fmu.metrics` against its fault-free twin (the same run without its faults, one more
simulation). Two runners simulate it:

* :class:`CosimRunner` (the default): one co-simulation of the scenario's SSP system (the FMUs
  of ``build/``) under our master :func:`pan_fmu.cosim.simulate`, the run's settings given as FMU
  parameters. The runner carries the ``.ssp`` archive as bytes; each worker process unpacks it
  once into a private temporary folder inside its own Dask local directory (removed with the
  worker, or at exit), so workers share no path and may be on other machines.
* :class:`LoopRunner`: the in-process loop of the library (:func:`pan_fmu.loop.simulate_loop`),
  no FMI: the reference the co-simulation reproduces, and a fallback.
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pan_fmu.campaign.config import CampaignConfig
from pan_fmu.campaign.report import Headline
from pan_fmu.campaign.sampling import Fault, RunSpec
from pan_fmu.plants.faults import FaultEvent, FaultSchedule

#: per worker process: sha256 of an .ssp archive -> its unpacked System
_SYSTEMS: dict[str, Any] = {}


def fault_schedule(faults: Sequence[Fault], m: int) -> FaultSchedule:
    """The :class:`~pan_fmu.plants.faults.FaultSchedule` of campaign faults (1-based -> 0-based).

    An effectiveness fault sets w_j of (6); a stuck actuator keeps w_j = 1 and applies its
    stuck value whatever it is commanded. With :meth:`Fault.from_token
    <pan_fmu.campaign.sampling.Fault.from_token>` this turns the ``faults`` column of
    ``summary.csv`` (or ``pan-fmu run --fault`` tokens) back into the run's schedule.

    Examples
    --------
    >>> faults = [Fault.from_token("3:effectiveness:0@4"), Fault.from_token("1:stuck:2.5@6")]
    >>> s = fault_schedule(faults, 3)
    >>> s.effectiveness(5.0).tolist(), s.applied(7.0, np.ones(3)).tolist()
    ([1.0, 1.0, 0.0], [2.5, 1.0, 0.0])
    """
    events = [FaultEvent(f.time, f.actuator - 1, f.value, None) if f.kind == "effectiveness"
              else FaultEvent(f.time, f.actuator - 1, 1.0, f.value) for f in faults]
    return FaultSchedule.from_events(m, events)


def reference_changes(scenario: str, reference: Sequence[tuple[str, float]]) -> dict[str, Any]:
    """Scenario fields for reference overrides (keys of
    :data:`~pan_fmu.campaign.config.REFERENCE_KEYS`; the ``reference`` column, ``key=value``).

    Examples
    --------
    >>> reference_changes("scalar", [("amplitude", 1.5)])
    {'reference_amplitude': 1.5}
    >>> reference_changes("vessel", [("x", 1.0)])["reference"].points.tolist()[1:]
    [[1.0, 0.0, 0.0], [1.0, 2.0, 3.141592653589793]]
    """
    ref = dict(reference)
    if not ref:
        return {}
    if scenario == "scalar":
        names = {"amplitude": "reference_amplitude", "period": "reference_period"}
        return {names[k]: v for k, v in ref.items()}
    from pan_fmu.control.positioning import Reference, paper_reference

    paper = paper_reference()
    x, y, psi = (ref.get(k, paper.points[-1][i]) for i, k in enumerate(("x", "y", "psi")))
    return {"reference": Reference(paper.times, [[0.0, 0.0, 0.0], [x, 0.0, 0.0], [x, y, psi]])}


def estimator_changes(base: Any, estimator: str, bias_frame: str) -> dict[str, Any]:
    """The scenario's ``rls`` with this estimator and bias frame, if either differs from the
    scenario's (an empty dict otherwise: the scenario's own settings object is kept).

    Examples
    --------
    >>> from pan_fmu.scenarios import VesselScenario
    >>> estimator_changes(VesselScenario(), "paper", "body")
    {}
    >>> estimator_changes(VesselScenario(), "stuck", "earth")["rls"].bias_frame
    'earth'
    """
    if (estimator, bias_frame) == (base.rls.estimator, base.rls.bias_frame):
        return {}
    return {"rls": base.rls.for_estimator(estimator, bias_frame=bias_frame)}


def scenario_of(spec: RunSpec) -> Any:
    """The scenario object of :mod:`pan_fmu.scenarios` that the run simulates.

    The estimator is the run's (``rls.estimator``, ``rls.bias_frame``); the stop time is the
    run's, which the campaign has put on the scenario's grid of communication steps (100 s of
    the vessel: 359 steps of 0.2785 s).

    Examples
    --------
    >>> from pan_fmu.campaign.config import default_config
    >>> from pan_fmu.campaign.sampling import draw_runs
    >>> spec = draw_runs(default_config("vessel", runs=1, seed=5, stop_time=100.0))[0]
    >>> scenario = scenario_of(spec)
    >>> round(scenario.stop_time, 4), scenario.seed == spec.seed, scenario.faults.times.size > 0
    (99.9815, True, True)
    """
    from pan_fmu.scenarios import SCENARIOS

    base = SCENARIOS[spec.scenario]()
    changes: dict[str, Any] = {
        "faults": fault_schedule(spec.faults, base.B_matrix.shape[1]),
        "stop_time": spec.stop_time,
        "adaptive": spec.adaptive,
        **reference_changes(spec.scenario, spec.reference),
    }
    if spec.excitation is not None:
        changes["excitation"] = spec.excitation
    changes.update(estimator_changes(base, spec.estimator, spec.bias_frame))
    if spec.scenario == "vessel":
        changes["seed"] = spec.seed
    return base.replace(**changes)


@dataclass(frozen=True)
class Runner:
    """A run function with the metric columns it returns and the metrics the report shows.

    Subclasses implement :meth:`simulate`; calling the runner returns the run's metrics.
    """

    metric_names: tuple[str, ...] = ()
    headlines: tuple[Headline, ...] = ()

    @property
    def system(self) -> str:
        """What the runs are simulated with (part of the campaign's fingerprint)."""
        return "in-process loop"

    def simulate(self, spec: RunSpec, scenario: Any) -> np.ndarray:
        """Run ``scenario``; return FMPy's result format (``time``, ``component.variable``)."""
        raise NotImplementedError

    def __call__(self, spec: RunSpec) -> dict[str, float]:
        """The run's metrics; a run with faults is simulated twice, the second time without
        them (its fault-free twin, which the faults' effect is measured against)."""
        from pan_fmu.campaign.measures import run_metrics

        scenario = scenario_of(spec)
        result = self.simulate(spec, scenario)
        twin = None
        if scenario.faults.times.size:
            healthy = FaultSchedule.healthy(scenario.B_matrix.shape[1])
            twin = self.simulate(spec, scenario.replace(faults=healthy))
        return run_metrics(result, scenario, self.metric_names, twin)


@dataclass(frozen=True)
class LoopRunner(Runner):
    """The in-process closed loop of the library, no FMI."""

    def simulate(self, spec: RunSpec, scenario: Any) -> np.ndarray:
        from pan_fmu.loop import simulate_loop

        return simulate_loop(scenario, spec.allocator, algorithm=spec.algorithm)


def _scratch() -> str | None:
    """The Dask worker's own local directory (removed with the worker), else the system's."""
    try:
        from distributed import get_worker

        return get_worker().local_directory
    except (ImportError, ValueError):  # no Dask (the run is in process), or not on a worker
        return None


def _unpack(ssp: bytes) -> Any:
    """The System of the archive ``ssp``, unpacked once per process into its own folder, its
    FMUs too (every run and its twin then start from the unpacked folders)."""
    from pan_fmu.cosim import read_ssp
    from pan_fmu.cosim.archive import extract

    key = hashlib.sha256(ssp).hexdigest()
    if key not in _SYSTEMS:
        folder = Path(tempfile.mkdtemp(prefix=f"pan_fmu_campaign_{key[:8]}_", dir=_scratch()))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        archive = folder / "system.ssp"
        archive.write_bytes(ssp)
        system = read_ssp(archive, extract(archive, folder / "system"))
        _SYSTEMS[key] = dataclasses.replace(system, components=tuple(
            dataclasses.replace(c, source=extract(c.source, folder / "fmus" / c.name))
            for c in system.components))
    return _SYSTEMS[key]


@dataclass(frozen=True)
class CosimRunner(Runner):
    """One co-simulation through the FMUs per run.

    Parameters
    ----------
    ssp : bytes
        The scenario's ``.ssp`` archive (its FMUs inside).
    """

    ssp: bytes = field(default=b"", repr=False)

    @property
    def system(self) -> str:
        """``sha256:<digest>`` of the ``.ssp`` archive: a rebuilt or edited one is another."""
        return "sha256:" + hashlib.sha256(self.ssp).hexdigest()

    def simulate(self, spec: RunSpec, scenario: Any) -> np.ndarray:
        from pan_fmu.campaign.parameters import run_parameters
        from pan_fmu.cosim import simulate

        system = _unpack(self.ssp)
        overrides = run_parameters(scenario, spec.allocator, spec.algorithm)
        return simulate(system.with_parameters(overrides), stop_time=spec.stop_time,
                        algorithm=spec.algorithm)


def scenario_archive(scenario: str) -> Path:
    """The scenario's ``build/<scenario>.ssp``, built by ``python build_fmu.py`` (``make build``).

    Raises
    ------
    FileNotFoundError
        If it has not been built, saying how to build it.
    """
    from pan_fmu.build import ROOT

    path = ROOT / "build" / f"{scenario}.ssp"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: build the FMUs and SSPs first "
                                "(`make build`, i.e. `python build_fmu.py`)")
    return path


def make_runner(config: CampaignConfig) -> Runner:
    """The runner ``config.runner`` names, for ``config.scenario``."""
    from pan_fmu.campaign.measures import headlines, metric_names

    names, heads = metric_names(config.scenario), headlines(config.scenario)
    if config.runner == "loop":
        return LoopRunner(names, heads)
    return CosimRunner(names, heads, ssp=scenario_archive(config.scenario).read_bytes())
