"""Named variants of the paper's scenarios: the settings the paper's claims and the estimator's
accuracy depend on, selectable by name, run in process (:func:`pan_fmu.loop.simulate_loop`).

The defaults of :mod:`pan_fmu.scenarios` are left as they are; a variant changes some scenario
fields, some fields of the RLS tuning and the weights of the optimisation-based allocation (44)
of the ``qp`` allocator. ``python -m pan_fmu.variants NAME`` prints what each allocator does in
the variant: the tracking IAE (whole run and the first 50 s), the faults' effect against the
fault-free twin (:func:`pan_fmu.metrics.fault_effects`), the allocation error and the final
effectiveness estimates (the commands of docs/reproducing.md).

Examples
--------
>>> VARIANTS["vessel-qp-weighted"].allocator_options("qp")
{'q_weight': 1.0, 'r_weight': 1.0}
>>> VARIANTS["vessel-qp-weighted"].allocator_options("pan")
{}
>>> VARIANTS["vessel-bias-tracking"].scenario().rls.bias_drift
2.0
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["Variant", "VARIANTS", "simulate_variant", "variant_metrics", "main"]


@dataclass(frozen=True)
class Variant:
    """A scenario of :mod:`pan_fmu.scenarios` with some settings changed.

    Parameters
    ----------
    base : {"scalar", "vessel"}
        The scenario changed.
    description : str
        What the variant shows (one line).
    changes : mapping, optional
        Scenario fields -> values (``excitation``, ``stop_time``...).
    rls : mapping, optional
        Fields of the scenario's :class:`~pan_fmu.adaptation.estimation.RLSSettings`.
    qp_weights : (float, float), optional
        ``(q_weight, r_weight)`` of (44) for the ``qp`` allocator; default its own (1e12, 1).
    reference : tuple of (str, float), optional
        Reference overrides, as ``pan-fmu run --reference`` (vessel ``x``, ``y``, ``psi``).
    """

    base: str
    description: str
    changes: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    rls: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    qp_weights: tuple[float, float] | None = None
    reference: tuple[tuple[str, float], ...] = ()

    def scenario(self, **changes: Any):
        """The variant's scenario object, with further ``changes`` (e.g. ``excitation``)."""
        from pan_fmu.campaign.runners import reference_changes
        from pan_fmu.scenarios import SCENARIOS

        base = SCENARIOS[self.base]()
        fields = {**self.changes, **reference_changes(self.base, self.reference), **changes}
        if self.rls:
            fields["rls"] = dataclasses.replace(base.rls, **self.rls)
        return base.replace(**fields)

    def allocator_options(self, allocator: str) -> dict[str, float]:
        """The allocation method's options in this variant (only ``qp`` takes the weights)."""
        if allocator != "qp" or self.qp_weights is None:
            return {}
        return {"q_weight": float(self.qp_weights[0]), "r_weight": float(self.qp_weights[1])}


#: the variants by name (``paper-*``: the scenarios' defaults, for comparison)
VARIANTS: dict[str, Variant] = {
    "paper-scalar": Variant("scalar", "the scalar scenario's defaults"),
    "paper-vessel": Variant("vessel", "the vessel scenario's defaults"),
    "scalar-qp-weighted": Variant(
        "scalar", "qp weighs the allocation error 100 against ||u||^2: less accurate than PAN",
        qp_weights=(100.0, 1.0)),
    "vessel-qp-weighted": Variant(
        "vessel", "qp weighs the allocation error 1 against ||u||^2: PAN better in y and psi",
        qp_weights=(1.0, 1.0)),
    "vessel-unsaturated": Variant(
        "vessel", "the surge set-point 0.5 bis instead of 2: no thrust saturates in the first 50 s",
        reference=(("x", 0.5),)),
    "vessel-bias-tracking": Variant(
        "vessel", "the RLS's current bias drifts 4 times faster (bias_drift 2 instead of 0.5)",
        rls=MappingProxyType({"bias_drift": 2.0})),
    "vessel-earth-bias": Variant(
        "vessel", "the RLS's current bias in the earth frame, turned by the measured heading, "
        "drifting twice as fast (bias_frame earth, bias_drift 1)",
        rls=MappingProxyType({"bias_frame": "earth", "bias_drift": 1.0})),
}


def simulate_variant(name: str, allocator: str = "pan", **changes: Any
                     ) -> tuple[Any, np.ndarray, np.ndarray | None]:
    """Run the variant ``name`` with ``allocator`` and, if it has faults, its fault-free twin.

    Parameters
    ----------
    name : str
        A key of :data:`VARIANTS`.
    allocator : str, optional
        The allocation method.
    **changes
        Further scenario fields (``excitation``, ``stop_time``, ``seed``).

    Returns
    -------
    (scenario, result, twin)
        The scenario object, the run and the run without faults (None without faults).

    Raises
    ------
    ValueError
        If ``name`` is not a variant.
    """
    from pan_fmu.loop import simulate_loop
    from pan_fmu.plants.faults import FaultSchedule

    if name not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, not {name!r}")
    variant = VARIANTS[name]
    scenario = variant.scenario(**changes)
    options = variant.allocator_options(allocator)
    result = simulate_loop(scenario, allocator, **options)
    twin = None
    if scenario.faults.times.size:
        healthy = scenario.replace(faults=FaultSchedule.healthy(scenario.B_matrix.shape[1]))
        twin = simulate_loop(healthy, allocator, **options)
    return scenario, result, twin


def variant_metrics(scenario: Any, result: np.ndarray, twin: np.ndarray | None,
                    early: float = 50.0) -> dict[str, float]:
    """The metrics :func:`main` prints: :func:`pan_fmu.metrics.summarize`, the tracking IAE of
    the first ``early`` seconds (``iae0-50 <field>``) and the final estimates (``w_hat end j``)."""
    from pan_fmu import metrics

    out = metrics.summarize(result, scenario, twin)
    window = metrics.tracking_iae(result, scenario.tracked(), (0.0, early))
    out.update({f"iae0-{early:g} {name}": value for name, value in window.items()})
    w_hat = metrics.columns(result, "allocator.w_hat")[-1]
    out.update({f"w_hat end {j}": float(w) for j, w in enumerate(w_hat, 1)})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pan_fmu.variants NAME [--allocators pan,qp] [--excitation A]``."""
    parser = argparse.ArgumentParser(prog="python -m pan_fmu.variants",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("name", choices=tuple(VARIANTS))
    parser.add_argument("--allocators", default="pan,qp,direct",
                        help="comma-separated allocation methods (default pan,qp,direct)")
    parser.add_argument("--excitation", type=float, default=None,
                        help="null-space excitation amplitude; default the variant's")
    args = parser.parse_args(argv)
    changes = {} if args.excitation is None else {"excitation": args.excitation}
    print(f"# {args.name}: {VARIANTS[args.name].description}")
    for allocator in args.allocators.split(","):
        try:
            values = variant_metrics(*simulate_variant(args.name, allocator, **changes))
        except ValueError as error:
            print(f"python -m pan_fmu.variants: error: {error}", file=sys.stderr)
            return 2
        print(f"{allocator}: " + ", ".join(f"{k} {v:.4g}" for k, v in values.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
