"""The native front makes fmi2DoStep itself, by the slave's step plan.

The same FMU with PythonFMU's binary alone (whose fmi2DoStep calls the slave's ``do_step`` by
name, every check in Python) must give the same values bit for bit and the same messages, on
the grid and off it, with NaN inputs, with outputs that stop being finite and when the slave
raises; and the same fmi2LastSuccessfulTime. A slave without a plan is stepped by PythonFMU.
"""

from __future__ import annotations

import contextlib
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from pythonfmu.enums import Fmi2Status
from test_fmus import FMI_WARNING, last_status
from test_memory_table import _Driven, _without_front

from pan_fmu.fmi import slave as slave_module
from pan_fmu.fmi.slave import BlockSlave

LAST_SUCCESSFUL_TIME, TERMINATED = 2, 3  # fmi2StatusKind
ERROR, FATAL = 3, 4
#: FMPy's call logger's name of each fmi2Status
STATUS_NAMES = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL"]
H = 0.1


@contextlib.contextmanager
def _made(fmus, tmp_path, name: str = "Allocator_n1m3"):
    """An FMU with the front and the same FMU with PythonFMU's binary alone, initialised."""
    made = [_Driven(fmus[name], "fronted"),
            _Driven(_without_front(fmus[name], tmp_path), "alone")]
    try:
        yield made
    finally:
        for driven in made:
            driven.close()


@pytest.fixture
def pair(fmus, tmp_path):
    with _made(fmus, tmp_path) as made:
        yield made


def _abandon(driven: _Driven) -> None:
    """Close nothing more of an instance after fmi2Fatal: the front's is freed by the test;
    PythonFMU's binary alone, whose fmi2DoStep destroyed its Python instance, crashes the
    process in a later garbage collection if it is freed, so it is left as it is."""
    driven.fmu.terminate = driven.fmu.freeInstance = lambda: None


def _step(driven: _Driven, k: int, row: np.ndarray) -> str:
    """Set the inputs, step from k h; FMPy's status of the step (an error status raises in
    FMPy and is returned here all the same)."""
    driven.fmu.setReal(driven.inputs, row.tolist())
    try:
        driven.fmu.doStep(k * H, H)
    except FMICallException:
        pass
    return last_status(driven, "fmi2DoStep")


def _counting(monkeypatch, names: tuple[str, ...]) -> dict[str, int]:
    """Count the calls of these methods of every slave."""
    calls = dict.fromkeys(names, 0)
    for name in names:
        method = getattr(BlockSlave, name)

        def counted(self, *args, method=method, name=name):
            calls[name] += 1
            return method(self, *args)

        monkeypatch.setattr(BlockSlave, name, counted)
    return calls


def test_the_front_steps_by_the_plan_and_pythonfmu_alone_by_do_step(fmus, tmp_path,
                                                                    monkeypatch):
    calls = _counting(monkeypatch, ("front_step", "do_step", "checked_step"))
    plain = _without_front(fmus["ScalarController"], tmp_path)
    for fmu, expected in ((fmus["ScalarController"], {"front_step": 5, "do_step": 0}),
                          (plain, {"front_step": 0, "do_step": 5})):
        driven = _Driven(fmu, "counted")
        try:
            calls.update(dict.fromkeys(calls, 0))
            driven.run(np.zeros((5, len(driven.inputs))), H)
            assert calls == expected | {"checked_step": expected["do_step"]}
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


def test_off_the_grid_and_at_a_time_that_is_not_finite_as_pythonfmu_alone(pair):
    """Times as libcosim counts them (h varying in its last bits), a host's own drift, a jump
    off the grid; then a NaN time: an error of that step (the block refuses it), and the
    instance goes on."""
    rows = np.tile([0.5, 0.2, 0.0], (8, 1))
    times = [k * H + d for k, d in enumerate([0, 3e-17, -1e-12, 2e-9, 0.003, 0, 1e-10, 0])]
    for driven in pair:
        driven.fmu.setDebugLogging(True, [])
        for t, row in zip(times, rows, strict=True):
            driven.fmu.setReal(driven.inputs, row.tolist())
            driven.fmu.doStep(t, H * (1 + 1e-15))
    fronted, alone = pair
    assert fronted.fmu.getReal(fronted.reals) == alone.fmu.getReal(alone.reals)
    for driven in pair:
        with pytest.raises(FMICallException) if driven is fronted else contextlib.nullcontext():
            driven.fmu.doStep(float("nan"), H)  # the front: fmi2Error; PythonFMU alone: fmi2OK
        assert "t must be finite" in driven.log[-1][1]
        driven.fmu.doStep(8 * H, H)
    assert last_status(fronted, "fmi2DoStep") == "OK"
    assert fronted.log == alone.log
    assert fronted.fmu.getReal(fronted.reals) == alone.fmu.getReal(alone.reals)


def test_outputs_that_stop_being_finite_are_written_by_python_as_pythonfmu_alone(fmus, tmp_path):
    """The plant driven with u = 1e308 overflows; the front leaves that step to the slave's
    Python, which holds the outputs at their last finite values and stops the block."""
    with _made(fmus, tmp_path, "ScalarPlant") as (fronted, alone):
        for driven in (fronted, alone):
            driven.fmu.setDebugLogging(True, [])
            for k in range(6):
                _step(driven, k, np.full(len(driven.inputs), 1e308))
        assert fronted.fmu.getReal(fronted.reals) == alone.fmu.getReal(alone.reals)
        assert np.isfinite(fronted.fmu.getReal(fronted.reals)).all()
        assert fronted.log == alone.log
        assert any("no longer finite" in message for _, message in fronted.log)


def test_a_slave_without_a_plan_is_stepped_by_pythonfmu(fmus, tmp_path, monkeypatch):
    """No plan (here front_plan says None, as for a slave with a do_step of its own):
    fmi2DoStep goes through PythonFMU, whose answer to a do_step that returns False is
    fmi2Discard, for both."""
    monkeypatch.setattr(BlockSlave, "front_plan", lambda self: None)
    monkeypatch.setattr(BlockSlave, "do_step", lambda self, t, h: t < 2 * H - 1e-9)
    with _made(fmus, tmp_path) as made:
        row = np.full(len(made[0].inputs), 0.1)
        seen = [[_step(driven, k, row) for k in range(3)] for driven in made]
        assert seen == [["OK", "OK", "DISCARD"]] * 2
        assert [d.fmu.getRealStatus(LAST_SUCCESSFUL_TIME) for d in made] == [2 * H] * 2
        assert [d.fmu.getBooleanStatus(TERMINATED) for d in made] == [True, True]


def test_a_slave_with_a_step_of_its_own_has_no_plan():
    script = Path(__file__).resolve().parents[1] / "models" / "panfmu_scalar_controller.py"
    spec = importlib.util.spec_from_file_location("native_step_controller", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ScalarControllerSlave = module.ScalarController

    class Own(ScalarControllerSlave):
        def do_step(self, current_time, step_size):
            return super().do_step(current_time, step_size)

    assert ScalarControllerSlave(instance_name="a", resources=".").front_plan() is not None
    assert Own(instance_name="b", resources=".").front_plan() is None


def test_a_slave_that_raises_is_fatal_and_the_instance_refuses_calls_after(pair, monkeypatch):
    """Fatal, after the messages the step logged before it raised (PythonFMU's order)."""
    def broken(self, t, h, inputs):
        self.log("logged before the raise", Fmi2Status.warning)
        raise RuntimeError("a bug in the slave")

    monkeypatch.setattr(BlockSlave, "_step_block", broken)
    fronted, alone = pair
    alone.fmu.setDebugLogging(True, [])  # PythonFMU alone passes no message on with logging off
    row = np.zeros(len(fronted.inputs))
    assert [_step(driven, 0, row) for driven in pair] == ["FATAL"] * 2
    for driven in pair:
        assert [status for status, _ in driven.log] == [FMI_WARNING, FATAL]
        assert driven.log[0][1] == "logged before the raise"
    assert "RuntimeError: a bug in the slave" in fronted.log[-1][1]
    with pytest.raises(FMICallException) as refused:  # refused, never into a failed instance
        fronted.fmu.doStep(H, H)
    assert refused.value.status == ERROR
    assert "refused" in fronted.log[-1][1]
    fronted.fmu.freeInstance()  # after fmi2Fatal only fmi2FreeInstance is left
    for driven in pair:
        _abandon(driven)


@pytest.mark.parametrize("shape", [(3, 1), (1, 3), ()])
def test_an_output_of_another_shape_is_numpys_to_take_or_refuse(fmus, tmp_path, monkeypatch,
                                                                shape):
    """w of shape (3, 1), (1, 3) or () for a variable of shape (3,): the front leaves it to the
    slave's Python, where numpy broadcasts it or refuses it, as for PythonFMU alone."""
    from pan_fmu.plants.scalar import PlantOutputs, ScalarPlant

    step = ScalarPlant.step
    monkeypatch.setattr(ScalarPlant, "step", lambda self, t, h, u: PlantOutputs(
        step(self, t, h, u).x, np.full(shape, 0.5)))
    with _made(fmus, tmp_path, "ScalarPlant") as (fronted, alone):
        statuses = [_step(driven, 0, np.ones(len(driven.inputs))) for driven in (fronted, alone)]
        assert statuses == (["FATAL"] * 2 if shape == (3, 1) else ["OK"] * 2)
        if shape != (3, 1):
            assert fronted.fmu.getReal(fronted.reals) == alone.fmu.getReal(alone.reals)
        else:
            fronted.fmu.freeInstance()
            for driven in (fronted, alone):
                _abandon(driven)


def test_a_front_of_another_layout_leaves_every_call_to_pythonfmu(fmus, tmp_path, monkeypatch):
    """An FMU built by another version of pan_fmu, in a process that imported this one: the
    versions differ, the front reads neither table nor plan, and nothing is lost."""
    monkeypatch.setattr(slave_module, "NATIVE_VERSION", slave_module.NATIVE_VERSION + 1)
    calls = _counting(monkeypatch, ("front_step", "do_step"))
    with _made(fmus, tmp_path, "ScalarController") as (fronted, alone):
        inputs = np.linspace(-1.0, 1.0, 5 * len(fronted.inputs)).reshape(5, -1)
        assert fronted.run(inputs, H) == alone.run(inputs, H)
    assert calls == {"front_step": 0, "do_step": 10}
