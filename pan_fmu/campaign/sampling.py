"""Drawing the campaign's runs from its fault distribution.

Case ``k`` of a campaign with seed ``s`` is drawn from its own generator,
``numpy.random.default_rng([s, k])``: a case does not depend on how many cases the campaign has or
in which order they run, so a campaign can be resumed or extended and still draw the same cases.
Each case is run once per allocator, on the same faults, current seed and reference, so the
allocators are compared pairwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pan_fmu.campaign.config import CampaignConfig

#: decimals kept of drawn fault times (s) and severities
TIME_DIGITS = 3
VALUE_DIGITS = 4


@dataclass(frozen=True)
class Fault:
    """One actuator fault from ``time`` on.

    Attributes
    ----------
    actuator : int
        1-based actuator index.
    time : float
        Onset, s.
    kind : {"effectiveness", "stuck"}
        ``effectiveness``: the effectiveness drops to ``value`` in [0, 1] (0 is a complete
        failure, the paper's w_i of equation (6)); ``stuck``: the actuator stays at ``value``
        (absolute, within its bounds) whatever it is commanded.
    value : float
    """

    actuator: int
    time: float
    kind: str
    value: float

    def token(self) -> str:
        """Compact text form ``actuator:kind:value@time``, as in ``pan-fmu run --fault``."""
        return f"{self.actuator}:{self.kind}:{self.value:.12g}@{self.time:.12g}"

    @classmethod
    def from_token(cls, token: str) -> Fault:
        """Parse :meth:`token`'s form back.

        Examples
        --------
        >>> Fault.from_token("2:effectiveness:0.5@61.3")
        Fault(actuator=2, time=61.3, kind='effectiveness', value=0.5)
        """
        try:
            head, time = token.split("@")
            actuator, kind, value = head.split(":")
            return cls(int(actuator), float(time), kind, float(value))
        except ValueError as exc:
            raise ValueError(f"fault: {token!r} is not of the form actuator:kind:value@time") \
                from exc


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs; plain, picklable data sent to a Dask worker.

    Attributes
    ----------
    run_id : str
        ``"<case>-<allocator>"``, unique in the campaign, the key of ``summary.csv``.
    case : int
    allocator : str
    scenario : str
    stop_time, timeout : float
        s (simulated, and wall time allowed for the run).
    algorithm : str
    adaptive : bool
    excitation : float or None
        None: the scenario's default amplitude.
    faults : tuple of Fault
    seed : int
        Seed of the current noise (vessel; unused by the scalar plant).
    reference : tuple of (str, float)
        Reference parameter overrides of the scenario.
    estimator : str
        The allocator's estimator (``RLSSettings.estimator``).
    bias_frame : str
        The frame of the estimator's bias (``RLSSettings.bias_frame``).
    """

    run_id: str
    case: int
    allocator: str
    scenario: str
    stop_time: float
    timeout: float
    algorithm: str
    adaptive: bool
    excitation: float | None
    faults: tuple[Fault, ...]
    seed: int
    reference: tuple[tuple[str, float], ...]
    estimator: str = "paper"
    bias_frame: str = "body"

    def parameters(self) -> dict[str, object]:
        """Return the run's parameters as the flat columns of ``summary.csv``."""
        return {
            "run_id": self.run_id, "case": self.case, "allocator": self.allocator,
            "scenario": self.scenario, "faults": " ".join(f.token() for f in self.faults),
            "seed": self.seed, "reference": " ".join(f"{k}={v:.12g}" for k, v in self.reference),
        }


def _draw_faults(config: CampaignConfig, rng: np.random.Generator) -> tuple[Fault, ...]:
    dist = config.faults
    n = dist.count.draw_int(rng)
    actuators = rng.choice(np.array(dist.actuators), size=n, replace=False)
    kinds = list(dist.kinds)
    faults = []
    for j in sorted(int(a) for a in actuators):
        kind = kinds[int(rng.choice(len(kinds), p=[dist.kinds[k] for k in kinds]))]
        sev = dist.effectiveness if kind == "effectiveness" else dist.stuck_at
        value = sev.draw(rng) * (1.0 if kind == "effectiveness" else config.umax)
        # rounded so that the text form in summary.csv and `pan-fmu run --fault` is exact
        faults.append(Fault(j, round(dist.time.draw(rng), TIME_DIGITS), kind,
                            round(value, VALUE_DIGITS)))
    return tuple(faults)


def draw_case(config: CampaignConfig, case: int) -> list[RunSpec]:
    """Draw case ``case`` and return its runs, one per allocator.

    Parameters
    ----------
    config : CampaignConfig
    case : int
        0-based case index.

    Returns
    -------
    list of RunSpec
    """
    rng = np.random.default_rng([config.seed, case])
    faults = _draw_faults(config, rng)
    seed = config.current_seeds.draw_int(rng)
    reference = tuple((k, round(r.draw(rng), VALUE_DIGITS))
                      for k, r in sorted(config.reference.items()))
    return [RunSpec(run_id=f"{case:05d}-{alloc}", case=case, allocator=alloc,
                    scenario=config.scenario, stop_time=config.stop_time,
                    timeout=config.timeout, algorithm=config.algorithm,
                    adaptive=config.adaptive, excitation=config.excitation, faults=faults,
                    seed=seed, reference=reference, estimator=config.estimator,
                    bias_frame=config.bias_frame)
            for alloc in config.allocators]


def draw_runs(config: CampaignConfig) -> list[RunSpec]:
    """Return every run of the campaign, case by case.

    Examples
    --------
    >>> from pan_fmu.campaign.config import default_config
    >>> runs = draw_runs(default_config("scalar", runs=2, seed=1))
    >>> [r.run_id for r in runs][:3]
    ['00000-pan', '00000-direct', '00000-qp']
    """
    return [spec for case in range(config.runs) for spec in draw_case(config, case)]
