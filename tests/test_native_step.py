"""The native front makes fmi2DoStep itself, by the slave's ``front_step``.

The same FMU with PythonFMU's binary alone (whose fmi2DoStep calls the slave's ``do_step`` by
name) must give the same values, the same messages with the same statuses, the same answer to a
slave that raises or asks to stop, and the same fmi2LastSuccessfulTime and fmi2Terminated.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from test_fmus import FMI_WARNING, last_status
from test_memory_table import _Driven, _without_front

from pan_fmu.fmi.slave import BlockSlave

LAST_SUCCESSFUL_TIME, TERMINATED = 2, 3  # fmi2StatusKind
ERROR = 3
#: FMPy's call logger's name of each fmi2Status
STATUS_NAMES = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL"]
H = 0.1


@pytest.fixture
def pair(fmus, tmp_path):
    """The Allocator FMU with the front, and with PythonFMU's binary alone (both initialised)."""
    fmu = fmus["Allocator_n1m3"]
    made = [_Driven(fmu, "fronted"), _Driven(_without_front(fmu, tmp_path), "alone")]
    yield made
    for driven in made:
        driven.close()


def _step(driven: _Driven, k: int, row: np.ndarray) -> str:
    """Set the inputs, step from k h; FMPy's status of the step (an error status raises in
    FMPy and is returned here all the same)."""
    driven.fmu.setReal(driven.inputs, row.tolist())
    try:
        driven.fmu.doStep(k * H, H)
    except FMICallException:
        pass
    return last_status(driven, "fmi2DoStep")


def test_the_front_calls_front_step_and_pythonfmu_alone_do_step(fmus, tmp_path, monkeypatch):
    calls = {"front_step": 0, "do_step": 0}
    for name in calls:
        method = getattr(BlockSlave, name)
        monkeypatch.setattr(BlockSlave, name, lambda self, t, h, m=method, n=name: (
            calls.__setitem__(n, calls[n] + 1), m(self, t, h))[1])
    for fmu, expected in ((fmus["ScalarController"], 5), (
            _without_front(fmus["ScalarController"], tmp_path), 0)):
        driven = _Driven(fmu, "counted")
        try:
            calls.update(front_step=0, do_step=0)
            driven.run(np.zeros((5, len(driven.inputs))), H)
            assert calls == {"front_step": expected, "do_step": 5}
        finally:
            driven.close()


def test_messages_of_steps_are_pythonfmus_and_set_the_step_status(pair):
    """A silent y, a NaN in v and a y again: two warnings and an OK-level notice, the same
    texts as PythonFMU hands over, and each step of the front returns the worst status it
    logged (PythonFMU alone returns fmi2OK from every step whose Python returned)."""
    rows = np.tile([0.5, 0.0, 0.0], (12, 1))  # v, y (silent), psi
    rows[4:, 1] = 0.2
    rows[7, 0] = np.nan
    fronted, alone = pair
    for driven in pair:  # PythonFMU alone passes no message on with logging off
        driven.fmu.setDebugLogging(True, [])
    worst, statuses = [], []
    for k, row in enumerate(rows):
        logged = len(fronted.log)
        statuses.append(_step(fronted, k, row))
        worst.append(max((status for status, _ in fronted.log[logged:]), default=0))
        assert _step(alone, k, row) == "OK"
    assert statuses == [STATUS_NAMES[level] for level in worst]
    assert fronted.log == alone.log
    assert worst.count(FMI_WARNING) >= 2 and len(fronted.log) >= 3
    assert any("non-finite input v[1]" in message for _, message in fronted.log)
    assert fronted.fmu.getReal(fronted.reals) == alone.fmu.getReal(alone.reals)


def test_last_successful_time_is_the_end_of_the_last_step(pair):
    for driven in pair:
        driven.run(np.full((3, len(driven.inputs)), 0.1), H)
    assert [d.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) for d in pair] == [3 * H] * 2
    assert [d.fmu.getBooleanStatus(TERMINATED) for d in pair] == [False, False]


def test_a_step_that_asks_to_stop_is_discarded(pair, monkeypatch):
    monkeypatch.setattr(BlockSlave, "do_step", lambda self, t, h: t < 2 * H - 1e-9)
    row = np.full(len(pair[0].inputs), 0.1)
    seen = [[_step(driven, k, row) for k in range(3)] for driven in pair]
    assert seen == [["OK", "OK", "DISCARD"]] * 2
    assert [d.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) for d in pair] == [2 * H] * 2
    assert [d.fmu.getBooleanStatus(TERMINATED) for d in pair] == [True, True]


def test_a_slave_that_raises_is_fatal_and_the_instance_refuses_calls_after(pair, monkeypatch):
    def broken(self, t, h):
        raise RuntimeError("a bug in the slave")

    monkeypatch.setattr(BlockSlave, "do_step", broken)
    fronted, alone = pair
    alone.fmu.setDebugLogging(True, [])  # PythonFMU alone passes no message on with logging off
    row = np.zeros(len(fronted.inputs))
    assert [_step(driven, 0, row) for driven in pair] == ["FATAL"] * 2
    for driven in pair:
        assert any("a bug in the slave" in message for _, message in driven.log)
    with pytest.raises(FMICallException) as refused:  # refused, never into a failed instance
        fronted.fmu.doStep(H, H)
    assert refused.value.status == ERROR
    assert "refused" in fronted.log[-1][1]
    for driven in list(pair):  # after fmi2Fatal only fmi2FreeInstance is left
        pair.remove(driven)
        driven.fmu.freeInstance()
