"""The in-process closed loop: the four blocks of a scenario stepped one step at a time, no FMI.

This is the reference the co-simulation of the same scenario must reproduce, and the monolithic
baseline of the co-simulation benchmark. It follows docs/closed-loop.md "Timing convention" exactly:

* every output holds its start value at t = 0 (recorded as the first row);
* time is counted in integer steps, t_k = k h;
* ``gauss-seidel``: blocks are stepped in :data:`~pan_fmu.scenarios.ORDER` (plant, observer,
  controller, allocator), each with the outputs its predecessors have just produced;
* ``jacobi``: every block is stepped with the outputs of the previous communication point.

The result is FMPy's format: a NumPy structured array, first field ``time``, then every output
of every block as ``component.variable`` (``plant.x``, ``allocator.u[2]``, ``plant.eta[3]``).
"""

from __future__ import annotations

import numpy as np

from pan_fmu.blocks import variables
from pan_fmu.scenarios import ORDER, SCENARIOS

__all__ = ["simulate_loop", "ALGORITHMS"]

ALGORITHMS = ("gauss-seidel", "jacobi")

#: FMI Integer outputs (recorded as int32)
_INTEGERS = {"allocator.status", "allocator.iterations"}


def _wiring(connections) -> dict[str, list[tuple[str, str, str, int | None]]]:
    """Component -> its ``(input, source, output, element)`` links, in the order of
    ``connections``; ``element`` is the 0-based index of an output named by one of its
    elements (``eta[3]``: ``eta``, 2), None for a whole output."""
    wiring: dict[str, list[tuple[str, str, str, int | None]]] = {name: [] for name in ORDER}
    for (target, name), (source, variable) in connections.items():
        base, _, index = variable.partition("[")
        element = int(index.rstrip("]")) - 1 if index else None
        wiring.setdefault(target, []).append((name, source, base, element))
    return wiring


def _inputs(links, outputs: dict) -> dict:
    """Keyword inputs of a component (its ``links``) from the current outputs of its sources."""
    return {name: getattr(outputs[source], variable) if element is None
            else getattr(outputs[source], variable)[element]
            for name, source, variable, element in links}


def _columns(outputs: dict) -> list[tuple[str, int, int, int, bool]]:
    """``(component, field, first column, width, scalar)`` of every output field, in row order.

    The order is that of :func:`~pan_fmu.blocks.variables` over :data:`ORDER`; column 0 is the
    time.
    """
    layout, column = [], 1
    for component in ORDER:
        for index, value in enumerate(outputs[component]):
            width = int(np.size(value))
            layout.append((component, index, column, width, np.ndim(value) == 0))
            column += width
    return layout


def _fill(row: np.ndarray, layout, outputs: dict) -> None:
    """Write the current ``outputs`` into one row of the table (the time excepted)."""
    for component, index, column, width, scalar in layout:
        value = outputs[component][index]
        if scalar:
            row[column] = value
        else:
            row[column : column + width] = value


def simulate_loop(
    scenario,
    allocator: str = "pan",
    *,
    algorithm: str = "gauss-seidel",
    stop_time: float | None = None,
    **options,
) -> np.ndarray:
    """Run one scenario in closed loop and return the trajectories.

    Parameters
    ----------
    scenario : ScalarScenario, VesselScenario or str
        The scenario (``"scalar"`` or ``"vessel"`` for the defaults).
    allocator : str
        Allocation strategy: pan, pinv, rpi, direct, qp.
    algorithm : str
        ``gauss-seidel`` (default) or ``jacobi``.
    stop_time : float, optional
        Default the scenario's ``stop_time``.
    **options
        Passed to the allocation strategy.

    Returns
    -------
    numpy.ndarray
        Structured array, one row per communication point (k = 0 .. steps).

    Examples
    --------
    >>> result = simulate_loop("scalar", "pinv", stop_time=1.0)
    >>> result.dtype.names[:3], result.shape
    (('time', 'plant.x', 'plant.w[1]'), (11,))
    """
    if isinstance(scenario, str):
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {scenario!r}")
        scenario = SCENARIOS[scenario]()
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    if stop_time is not None:
        scenario = scenario.replace(stop_time=float(stop_time))
    blocks = scenario.blocks(allocator, algorithm, **options)
    wiring = _wiring(scenario.connections)
    h, steps = scenario.step, scenario.steps
    outputs = {name: blocks[name].outputs for name in ORDER}
    names = ["time"] + [f"{component}.{name}" for component in ORDER
                        for name in variables(outputs[component])]
    layout = _columns(outputs)
    table = np.empty((steps + 1, len(names)))
    table[:, 0] = np.arange(steps + 1) * h
    _fill(table[0], layout, outputs)
    gauss_seidel = algorithm == "gauss-seidel"
    for k in range(steps):
        t = k * h
        source = outputs if gauss_seidel else dict(outputs)
        for name in ORDER:
            outputs[name] = blocks[name].step(t, h, **_inputs(wiring[name], source))
        _fill(table[k + 1], layout, outputs)
    dtype = [(name, np.int32 if name in _INTEGERS else np.float64) for name in names]
    result = np.zeros(steps + 1, dtype=dtype)
    for column, name in enumerate(names):
        result[name] = table[:, column]
    return result
