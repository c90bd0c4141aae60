"""The order of a Gauss-Seidel sweep, from the connection graph and the output dependencies.

A connection ``A.y -> B.u`` forces ``A`` to be stepped before ``B`` when some output of ``B``
depends on ``u`` directly (FMI 2.0 ``ModelStructure/Outputs/Unknown/@dependencies``; an
``Unknown`` without the attribute depends on every input). Every other connection can carry the
value of the previous communication point: that is where a loop is broken. The order is the
topological order of the forced links, ties broken by the order of the components in the
system; a loop of forced links is an algebraic loop, reported with its connections.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from pan_fmu.cosim.system import Connection

#: output name -> the inputs it depends on directly (``None``: on every input)
Dependencies = Mapping[str, frozenset[str] | None]


class AlgebraicLoopError(ValueError):
    """No Gauss-Seidel order exists: the connections listed form a direct-feedthrough loop."""

    def __init__(self, loop: Sequence[Connection]):
        self.loop = tuple(loop)
        links = ", ".join(str(c) for c in self.loop)
        super().__init__(
            f"algebraic loop {links}: every input on it has an output that depends on it "
            "directly, so no connection of the loop can be broken"
        )


def feeds_through(dependencies: Dependencies, variable: str) -> bool:
    """True if some output depends directly on the input ``variable``."""
    return any(d is None or variable in d for d in dependencies.values())


def gauss_seidel_order(
    names: Sequence[str],
    connections: Sequence[Connection],
    dependencies: Mapping[str, Dependencies],
) -> list[str]:
    """Return the component names in the order of a Gauss-Seidel sweep.

    Parameters
    ----------
    names : sequence of str
        The components, in system order (breaks ties).
    connections : sequence of Connection
        The links of the system.
    dependencies : mapping of str to Dependencies
        Per component, each output's direct dependencies on its inputs.

    Returns
    -------
    list of str
        Every name once; a component comes after each one it depends on directly.

    Raises
    ------
    AlgebraicLoopError
        If the direct-feedthrough links form a loop.

    Examples
    --------
    >>> links = [Connection("plant", "x", "ctrl", "x"), Connection("ctrl", "v", "plant", "u")]
    >>> deps = {"plant": {"x": frozenset()}, "ctrl": {"v": frozenset({"x"})}}
    >>> gauss_seidel_order(["ctrl", "plant"], links, deps)
    ['plant', 'ctrl']
    """
    forced = [c for c in connections
              if feeds_through(dependencies[c.end_component], c.end_variable)]
    remaining = list(names)
    order: list[str] = []
    while remaining:
        ready = [n for n in remaining
                 if not any(c.end_component == n and c.start_component in remaining
                            for c in forced)]
        if not ready:
            raise AlgebraicLoopError(_find_loop(remaining, forced))
        order.append(ready[0])
        remaining.remove(ready[0])
    return order


def algebraic_loops(
    names: Sequence[str],
    connections: Sequence[Connection],
    dependencies: Mapping[str, Dependencies],
) -> list[list[Connection]]:
    """Every algebraic loop of the system: one loop of forced links (direct feedthrough) per
    group of components that such links tie together, in system order.

    Examples
    --------
    >>> links = [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")]
    >>> deps = {"a": {"y": frozenset({"u"})}, "b": {"y": None}}
    >>> [str(c) for c in algebraic_loops(["a", "b"], links, deps)[0]]
    ['a.y -> b.u', 'b.y -> a.u']
    """
    forced = [c for c in connections
              if feeds_through(dependencies[c.end_component], c.end_variable)]
    remaining = list(names)
    while True:  # take away every component that no forced link reaches from a remaining one
        ready = [n for n in remaining if not any(c.end_component == n and c.start_component in
                                                 remaining for c in forced)]
        if not ready:
            break
        remaining = [n for n in remaining if n not in ready]
    while True:  # ... and every one that reaches no remaining one
        ready = [n for n in remaining if not any(c.start_component == n and c.end_component in
                                                 remaining for c in forced)]
        if not ready:
            break
        remaining = [n for n in remaining if n not in ready]
    loops = []
    while remaining:
        loop = _find_loop(remaining, forced)
        loops.append(loop)
        members = {c.end_component for c in loop}
        reach = set(members)  # the whole group tied to this loop (both ways) is reported once
        grown = True
        while grown:
            more = {c.end_component for c in forced if c.start_component in reach
                    and c.end_component in remaining} | {
                c.start_component for c in forced if c.end_component in reach
                and c.start_component in remaining}
            grown = not more <= reach
            reach |= more
        remaining = [n for n in remaining if n not in reach]
    return loops


def _find_loop(names: Sequence[str], forced: Sequence[Connection]) -> list[Connection]:
    """A cycle of forced links among ``names`` (each of which has a forced predecessor)."""
    incoming = {n: next(c for c in forced if c.end_component == n and c.start_component in names)
                for n in names}
    path = [names[0]]
    while path.count(path[-1]) < 2:
        path.append(incoming[path[-1]].start_component)
    start = path.index(path[-1])
    cycle = path[start:]
    return [incoming[n] for n in reversed(cycle[:-1])]
