"""The campaign's configuration: its schema, its defaults and its validation.

A campaign is one scenario, a set of allocators and a distribution of faults, current seeds and
references. It is given either in full as a small TOML file (:func:`load_config`) or in the short
form of the command line (:func:`default_config`), and it is checked entirely before anything
runs: every mistake is a :class:`ValueError` naming the offending key.

The schema (every key but ``campaign.scenario`` is optional)::

    [campaign]
    scenario   = "vessel"                   # "scalar" | "vessel"
    runs       = 200                        # fault cases; each is run with every allocator
    seed       = 1                          # seed of the draws: same seed, same campaign
    allocators = ["pan", "direct", "qp"]    # any of pan, pinv, rpi, direct, qp
    stop_time  = 557.0                      # s, rounded to whole steps; default: the scenario's
    timeout    = 600.0                      # s of wall time per run before it counts as failed
    algorithm  = "gauss-seidel"             # master algorithm: "jacobi" | "gauss-seidel"
    adaptive   = true                       # RLS estimation of the effectiveness on/off
    estimator  = "paper"                    # "paper": the scenario's RLS of w; "stuck": also
                                            # stuck positions; "stabilised": the default of
                                            # exported allocators (docs/estimation.md)
    bias_frame = "body"                     # the estimator's bias: "body" | "earth" (vessel)
    excitation = 0.02                       # null-space excitation amplitude; default: scenario's
    runner     = "cosim"                    # "cosim": FMUs under our master; "loop": in-process

    [faults]
    count      = [1, 2]                     # how many actuators fail in one case (inclusive)
    actuators  = [1, 2, 3, 4, 5, 6]         # the candidates, 1-based; default: all of them
    time       = [30.0, 300.0]              # s, fault onset, drawn uniformly
    kinds      = { effectiveness = 0.8, stuck = 0.2 }  # probability of each kind of fault
    effectiveness = [0.0, 0.8]              # remaining effectiveness w, drawn uniformly
    stuck_at   = [-0.5, 0.5]                # stuck: position as a fraction of the bound umax

    [current]                               # vessel only
    seeds      = [0, 1000000]               # seed of the current noise, drawn per case (an FMI
                                            # Integer of the plant: 0 to 2**31 - 1)

    [reference]                             # reference overrides, drawn per case
    amplitude  = [0.5, 2.0]                 # scalar: square wave amplitude; also "period" (s)
    # vessel: "x", "y" (bis lengths), "psi" (rad): the set-points of (58), (x, 0, 0) from
    # 5.57 s and (x, y, psi) from 278.5 s instead of (2, 0, 0) and (2, 2, pi)

Every scalar in ``[faults]``, ``[current]`` and ``[reference]`` may be a fixed number or a
``[low, high]`` pair drawn uniformly (integers for ``count`` and ``seeds``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pan_fmu.adaptation.estimation import BIAS_FRAMES, ESTIMATORS
from pan_fmu.blocks import whole_steps
from pan_fmu.fmi.integer import INT_MAX
from pan_fmu.scenarios import SCENARIOS as SCENARIO_MODELS


def _facts(model) -> tuple[int, float, float, float]:
    return model.B_matrix.shape[1], model.stop_time, model.umax, model.step


#: scenario -> (actuators, default stop time in s, actuator bound umax, communication step in s),
#: read from :mod:`pan_fmu.scenarios`
SCENARIOS: dict[str, tuple[int, float, float, float]] = {
    name: _facts(model()) for name, model in SCENARIO_MODELS.items()}
ALLOCATORS = ("pan", "pinv", "rpi", "direct", "qp")
ALGORITHMS = ("jacobi", "gauss-seidel")
RUNNERS = ("cosim", "loop")
#: reference parameters a campaign may draw, per scenario (see the module docstring)
REFERENCE_KEYS = {"scalar": ("amplitude", "period"), "vessel": ("x", "y", "psi")}
FAULT_KINDS = ("effectiveness", "stuck")
DEFAULT_ALLOCATORS = ("pan", "direct", "qp")  # the paper's three methods
#: fault onset window as a fraction of the stop time when no ``faults.time`` is given
DEFAULT_ONSET = (0.1, 0.6)


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` to draw from; ``low == high`` is a fixed value."""

    low: float
    high: float

    def draw(self, rng: Any) -> float:
        """Return a uniform draw from ``rng`` (a :class:`numpy.random.Generator`)."""
        return float(rng.uniform(self.low, self.high)) if self.high > self.low else self.low

    def draw_int(self, rng: Any) -> int:
        """Return a uniform integer draw in ``[low, high]`` inclusive."""
        return int(rng.integers(int(self.low), int(self.high) + 1))


@dataclass(frozen=True)
class FaultDistribution:
    """How the faults of one case are drawn (see the module docstring for each field)."""

    count: Range
    actuators: tuple[int, ...]
    time: Range
    kinds: dict[str, float]
    effectiveness: Range
    stuck_at: Range


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign: everything needed to draw and run every case.

    Examples
    --------
    >>> cfg = default_config("scalar", runs=4, seed=3)
    >>> cfg.scenario, cfg.runs, cfg.allocators
    ('scalar', 4, ('pan', 'direct', 'qp'))
    """

    scenario: str
    runs: int
    seed: int
    allocators: tuple[str, ...]
    stop_time: float
    timeout: float
    algorithm: str
    adaptive: bool
    excitation: float | None
    runner: str
    faults: FaultDistribution
    current_seeds: Range
    reference: dict[str, Range] = field(default_factory=dict)
    estimator: str = "paper"
    bias_frame: str = "body"

    @property
    def n_actuators(self) -> int:
        """Number of actuators of the scenario's plant."""
        return SCENARIOS[self.scenario][0]

    @property
    def umax(self) -> float:
        """Actuator bound of the scenario's plant (a stuck position is ``stuck_at * umax``)."""
        return SCENARIOS[self.scenario][2]

    def to_dict(self) -> dict[str, Any]:
        """Return the configuration as plain data (its fingerprint in the output folder)."""
        return asdict(self)


def _fail(key: str, message: str) -> ValueError:
    return ValueError(f"campaign config: {key}: {message}")


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(key, f"expected a finite number, got {value!r}")
    return float(value)


def _range(key: str, value: Any, low: float = -math.inf, high: float = math.inf) -> Range:
    """Parse a number or a ``[low, high]`` pair, checked against ``[low, high]``."""
    pair = value if isinstance(value, list | tuple) else [value, value]
    if len(pair) != 2:
        raise _fail(key, f"expected a number or a [low, high] pair, got {value!r}")
    lo, hi = _number(key, pair[0]), _number(key, pair[1])
    if lo > hi:
        raise _fail(key, f"low {lo} is greater than high {hi}")
    if lo < low or hi > high:
        raise _fail(key, f"values must lie within [{low}, {high}], got [{lo}, {hi}]")
    return Range(lo, hi)


def _choice(key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise _fail(key, f"{value!r} is not one of {', '.join(allowed)}")
    return value


def _bias_frame(value: Any, scenario: str) -> str:
    frame = _choice("campaign.bias_frame", value, BIAS_FRAMES)
    if frame == "earth" and scenario != "vessel":
        raise _fail("campaign.bias_frame", f"'earth' needs a heading: the vessel only, not "
                                           f"{scenario!r}")
    return frame


def _positive_int(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise _fail(key, f"expected a positive integer, got {value!r}")
    return value


def _unknown_keys(section: str, table: dict[str, Any], known: set[str]) -> None:
    extra = sorted(set(table) - known)
    if extra:
        raise _fail(f"{section}.{extra[0]}", f"unknown key (known: {', '.join(sorted(known))})")


def _table(data: dict[str, Any], name: str) -> dict[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise _fail(name, "expected a table")
    return table


def _parse_kinds(value: Any) -> dict[str, float]:
    if not isinstance(value, dict) or not value:
        raise _fail("faults.kinds", "expected a table such as "
                    f"{{ effectiveness = 0.8, stuck = 0.2 }}, got {value!r}")
    kinds = {_choice("faults.kinds", k, FAULT_KINDS): _number(f"faults.kinds.{k}", p)
             for k, p in value.items()}
    if any(p < 0 for p in kinds.values()) or sum(kinds.values()) <= 0:
        raise _fail("faults.kinds", "probabilities must be >= 0 and not all zero")
    total = sum(kinds.values())
    return {k: p / total for k, p in kinds.items()}


def _parse_actuators(value: Any, m: int) -> tuple[int, ...]:
    if not isinstance(value, list) or not value:
        raise _fail("faults.actuators", f"expected a non-empty list of 1-based indices, got "
                    f"{value!r}")
    for j in value:
        if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= m:
            raise _fail("faults.actuators", f"{j!r} is not an actuator index in 1..{m}")
    if len(set(value)) != len(value):
        raise _fail("faults.actuators", "an actuator is listed twice")
    return tuple(value)


def _parse_faults(table: dict[str, Any], m: int, stop_time: float) -> FaultDistribution:
    known = {"count", "actuators", "time", "kinds", "effectiveness", "stuck_at"}
    _unknown_keys("faults", table, known)
    actuators = _parse_actuators(table.get("actuators", list(range(1, m + 1))), m)
    count = _range("faults.count", table.get("count", [1, 2]), 0, len(actuators))
    if count.low != int(count.low) or count.high != int(count.high):
        raise _fail("faults.count", "expected integers")
    onset = [f * stop_time for f in DEFAULT_ONSET]
    return FaultDistribution(
        count=count,
        actuators=actuators,
        time=_range("faults.time", table.get("time", onset), 0.0, stop_time),
        kinds=_parse_kinds(table.get("kinds", {"effectiveness": 0.8, "stuck": 0.2})),
        effectiveness=_range("faults.effectiveness", table.get("effectiveness", [0.0, 0.8]),
                             0.0, 1.0),
        stuck_at=_range("faults.stuck_at", table.get("stuck_at", [-0.5, 0.5]), -1.0, 1.0),
    )


def _parse_allocators(value: Any) -> tuple[str, ...]:
    if not isinstance(value, list | tuple) or not value:
        raise _fail("campaign.allocators", f"expected a non-empty list, got {value!r}")
    names = tuple(_choice("campaign.allocators", a, ALLOCATORS) for a in value)
    if len(set(names)) != len(names):
        raise _fail("campaign.allocators", "an allocator is listed twice")
    return names


def parse_config(data: dict[str, Any]) -> CampaignConfig:
    """Validate plain data (a parsed TOML document) into a :class:`CampaignConfig`.

    Parameters
    ----------
    data : dict
        Tables ``campaign`` (required), ``faults``, ``current``, ``reference``.

    Returns
    -------
    CampaignConfig

    Raises
    ------
    ValueError
        Naming the first offending key, e.g. ``campaign config: faults.time: ...``.

    Examples
    --------
    >>> cfg = parse_config({"campaign": {"scenario": "vessel", "runs": 2}})
    >>> cfg.stop_time, cfg.faults.actuators
    (557.0, (1, 2, 3, 4, 5, 6))
    """
    _unknown_keys("", data, {"campaign", "faults", "current", "reference"})
    camp = _table(data, "campaign")
    known = {"scenario", "runs", "seed", "allocators", "stop_time", "timeout", "algorithm",
             "adaptive", "estimator", "bias_frame", "excitation", "runner"}
    _unknown_keys("campaign", camp, known)
    if "scenario" not in camp:
        raise _fail("campaign.scenario", "missing (scalar or vessel)")
    scenario = _choice("campaign.scenario", camp["scenario"], tuple(SCENARIOS))
    m, default_stop, _, step = SCENARIOS[scenario]
    stop_time = _number("campaign.stop_time", camp.get("stop_time", default_stop))
    if stop_time <= 0:
        raise _fail("campaign.stop_time", f"must be > 0, got {stop_time}")
    stop_time = whole_steps(stop_time, step) * step
    timeout = _number("campaign.timeout", camp.get("timeout", 600.0))
    if timeout <= 0:
        raise _fail("campaign.timeout", f"must be > 0, got {timeout}")
    seed = camp.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail("campaign.seed", f"expected an integer >= 0, got {seed!r}")
    adaptive = camp.get("adaptive", True)
    if not isinstance(adaptive, bool):
        raise _fail("campaign.adaptive", f"expected true or false, got {adaptive!r}")
    excitation = camp.get("excitation")
    if excitation is not None and not 0 <= _number("campaign.excitation", excitation) <= 1:
        raise _fail("campaign.excitation", f"must be in [0, 1], got {excitation}")
    current = _table(data, "current")
    _unknown_keys("current", current, {"seeds"})
    reference = _table(data, "reference")
    _unknown_keys("reference", reference, set(REFERENCE_KEYS[scenario]))
    return CampaignConfig(
        scenario=scenario,
        runs=_positive_int("campaign.runs", camp.get("runs", 10)),
        seed=seed,
        allocators=_parse_allocators(camp.get("allocators", list(DEFAULT_ALLOCATORS))),
        stop_time=stop_time,
        timeout=timeout,
        algorithm=_choice("campaign.algorithm", camp.get("algorithm", "gauss-seidel"),
                          ALGORITHMS),
        adaptive=adaptive,
        estimator=_choice("campaign.estimator", camp.get("estimator", "paper"), ESTIMATORS),
        bias_frame=_bias_frame(camp.get("bias_frame", "body"), scenario),
        excitation=None if excitation is None else float(excitation),
        runner=_choice("campaign.runner", camp.get("runner", "cosim"), RUNNERS),
        faults=_parse_faults(_table(data, "faults"), m, stop_time),
        current_seeds=_range("current.seeds", current.get("seeds", [0, INT_MAX]), 0, INT_MAX),
        reference={k: _range(f"reference.{k}", v, 1e-9 if k == "period" else -math.inf)
                   for k, v in reference.items()},
    )


def load_config(path: str | Path, **overrides: Any) -> CampaignConfig:
    """Read and validate a campaign TOML file.

    Parameters
    ----------
    path : str or Path
        The TOML file (schema in the module docstring).
    **overrides
        ``[campaign]`` keys that replace the file's (the command line's ``--runs`` etc.);
        None values are ignored.

    Returns
    -------
    CampaignConfig

    Raises
    ------
    ValueError
        If the file is not valid TOML or a key is wrong (the message names it).
    """
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"config: {path}: {exc}") from exc
    campaign = _table(data, "campaign")
    campaign.update({k: v for k, v in overrides.items() if v is not None})
    return parse_config({**data, "campaign": campaign})


def default_config(scenario: str, runs: int, **campaign: Any) -> CampaignConfig:
    """Return the short-form campaign: the default fault distribution for ``scenario``.

    Parameters
    ----------
    scenario : {"scalar", "vessel"}
    runs : int
        Number of fault cases.
    **campaign
        Further ``[campaign]`` keys (seed, stop_time, allocators, timeout, algorithm, adaptive,
        estimator, bias_frame, excitation, runner); None values are ignored. The fault window
        scales with the stop time.

    Returns
    -------
    CampaignConfig
    """
    table = {"scenario": scenario, "runs": runs}
    table.update({k: v for k, v in campaign.items() if v is not None})
    return parse_config({"campaign": table})
