"""The master on every FMI type and SSP feature it reads, against FMPy and libcosim.

The FMUs: ``Signals`` (PythonFMU, FMI 2.0: sources and sampled copies of a Real in metres, an
Integer, a Boolean, a String and an Enumeration, ``tests/cosim_fmus/Signals.py``), variants of it
in other units or enumerations (built here from a subclass), ``signals3`` (C, FMI 3.0: the same
for Float64, Float32, Int32, Int8, UInt64, Boolean, String, Enumeration) and ``ending2`` (C, FMI
2.0: ends the run with fmi2Discard at ``end_time``), compiled here (``tests/cosim_c_fmus.py``);
``Integrator``, ``Gain`` and ``Feedthrough`` of ``tests/test_cosim.py``.
"""

from __future__ import annotations

import re
import warnings
import zipfile
from pathlib import Path

import cosim_c_fmus
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.ssp.ssd import read_ssd
from pythonfmu import FmuBuilder

from pan_fmu.cosim import (
    BooleanMapping,
    Component,
    Connection,
    CosimError,
    CosimWarning,
    EnumerationMapping,
    IntegerMapping,
    LinearTransformation,
    System,
    UnitDefinition,
    pack_ssp,
    read_ssp,
    simulate,
    slaves,
)
from pan_fmu.cosim.archive import unpacked
from pan_fmu.cosim.libcosim import simulate_libcosim

SOURCES = Path(__file__).parent / "cosim_fmus"
H = 0.1
METRE = UnitDefinition("m", (0, 1, 0, 0, 0, 0, 0, 0))
MILLIMETRE = UnitDefinition("mm", (0, 1, 0, 0, 0, 0, 0, 0), factor=0.001)


def _variant(folder: Path, name: str, unit: str, definition: dict, items: tuple) -> Path:
    """``Signals`` with ``x*`` in ``unit`` and the enumeration ``items``, built from a copy of
    its script (a script whose module holds one slave class: PythonFMU looks its class up
    among the module's members)."""
    text = (SOURCES / "Signals.py").read_text()
    text = text.replace("class Signals(", f"class {name}(")
    text = text.replace('"x_in": "m", "x": "m", "x_copy": "m"',
                        f'"x_in": "{unit}", "x": "{unit}", "x_copy": "{unit}"')
    text = text.replace('UNIT_DEFINITIONS = {"m": {"m": "1"}}',
                        f'UNIT_DEFINITIONS = {{"{unit}": {definition!r}}}')
    text = text.replace('MODES = (("off", 1), ("on", 2), ("fault", 3))', f"MODES = {items!r}")
    script = folder / f"{name}.py"
    script.write_text(text)
    return FmuBuilder.build_FMU(script, dest=folder, project_files=[SOURCES / "_structure.py"])


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Every test FMU of this module, built once."""
    folder = tmp_path_factory.mktemp("signal_fmus")
    built = {name: FmuBuilder.build_FMU(SOURCES / f"{name}.py", dest=folder,
                                        project_files=[SOURCES / "_structure.py"])
             for name in ("Signals", "Integrator", "Gain", "Feedthrough")}
    built["SignalsMM"] = _variant(folder, "SignalsMM", "mm", {"m": "1", "factor": "0.001"},
                                  (("off", 1), ("on", 2), ("fault", 3)))
    built["SignalsS"] = _variant(folder, "SignalsS", "s", {"s": "1"},
                                 (("off", 1), ("on", 2), ("fault", 3)))
    built["SignalsPhase"] = _variant(folder, "SignalsPhase", "m", {"m": "1"},
                                     (("idle", 5), ("on", 6), ("fault", 7)))
    built["signals3"] = cosim_c_fmus.build("signals3.c", "signals3", "3",
                                           cosim_c_fmus.signals3_description(), folder)
    built["ending2"] = cosim_c_fmus.build("ending2.c", "ending2", "2",
                                          cosim_c_fmus.ending2_description(), folder)
    return built


def pair(fmus, links, a="Signals", b="Signals", stop=0.5, values=None) -> System:
    """The FMUs ``a`` and ``b`` (components a and b, ``values`` their parameters by
    component) connected ``a.out -> b.in`` for each ``(out, in)`` of ``links`` (or as a
    Connection of ``links`` says)."""
    values = values or {}
    connections = tuple(link if isinstance(link, Connection) else Connection("a", link[0], "b",
                                                                              link[1])
                        for link in links)
    return System("pair", (Component("a", fmus[a], values.get("a", {})),
                           Component("b", fmus[b], values.get("b", {}))),
                  connections, stop_time=stop, step_size=H)


# --- types ---------------------------------------------------------------------------------------

def test_integer_boolean_and_string_connections_run_as_libcosim_runs_them(fmus, tmp_path):
    system = pair(fmus, [("x", "x_in"), ("n", "n_in"), ("flag", "flag_in"), ("text", "text_in")])
    record = ["a.x", "a.n", "a.flag", "a.text", "b.x_copy", "b.n_copy", "b.flag_copy",
              "b.text_copy"]
    ssp = pack_ssp(system, tmp_path / "pair.ssp")
    ours = simulate(ssp, record=record)
    theirs = simulate_libcosim(ssp, record=record)
    assert ours.dtype == theirs.dtype
    for name in record:  # libcosim counts time in nanoseconds: a.x = t in the last bits
        if ours.dtype[name] == np.float64:
            np.testing.assert_allclose(ours[name], theirs[name], rtol=1e-15)
        else:
            np.testing.assert_array_equal(ours[name], theirs[name])
    np.testing.assert_array_equal(ours["b.n_copy"][1:], ours["a.n"][:-1])
    assert list(ours["b.text_copy"]) == ["step 0"] + [f"step {k}" for k in range(5)]
    assert ours.dtype["b.flag_copy"] == np.bool_ and ours.dtype["b.text_copy"] == np.dtype(object)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_every_fmi2_type_is_recorded_and_crosses(fmus, algorithm):
    links = [("x", "x_in"), ("n", "n_in"), ("flag", "flag_in"), ("text", "text_in"),
             ("mode", "mode_in")]
    result = simulate(pair(fmus, links), algorithm=algorithm)
    for out, copy in (("x", "x_copy"), ("n", "n_copy"), ("flag", "flag_copy"),
                      ("text", "text_copy"), ("mode", "mode_copy")):
        # b steps after a (Gauss-Seidel) or with a's outputs of the step before (Jacobi); at
        # t = 0 its copy holds what the exchange of the start values set, a's output
        sent = result[f"a.{out}"][1:] if algorithm == "gauss-seidel" else result[f"a.{out}"][:-1]
        assert list(result[f"b.{copy}"][1:]) == list(sent), copy
        assert result[f"b.{copy}"][0] == result[f"a.{out}"][0]
        assert result[f"a.{copy}"][0] == {"x": 0.5, "n": 7, "flag": True, "text": "start",
                                         "mode": 2}[out]  # a's inputs keep their starts
    assert result.dtype["a.mode"] == np.int32 and list(result["a.mode"]) == [1, 2, 3, 1, 2, 3]


def test_a_type_mismatch_is_refused_naming_both_ends_and_types(fmus, tmp_path):
    for links, message in (
            ([("x", "n_in")], "connection 'a.x -> b.n_in': a.x is a Real and b.n_in is an "
                              "Integer"),
            ([("text", "flag_in")], "a.text is a String and b.flag_in is a Boolean"),
            ([("flag", "n_in")], "a.flag is a Boolean and b.n_in is an Integer")):
        system = pair(fmus, links)
        with pytest.raises(ValueError, match=re.escape(message)):
            simulate(system)
        with pytest.raises(ValueError, match=re.escape(message)):
            pack_ssp(system, tmp_path / "bad.ssp")
    assert not (tmp_path / "bad.ssp").exists()


def test_integers_reach_enumerations_when_they_are_items(fmus):
    """Integer -> Enumeration: the count 0, 1, 2, ... mapped 0 -> 3 is an item of Mode
    (1, 2, 3) up to 3; the run stops when 4 arrives, naming the connection."""
    system = pair(fmus, [Connection("a", "n", "b", "mode_in", IntegerMapping({0: 3}))], stop=1.0)
    message = r"connection 'a\.n -> b\.mode_in'.*4 cannot reach b\.mode_in, which takes an item " \
        r"of \[1, 2, 3\]"
    with pytest.raises(CosimError, match=message) as error:
        simulate(system)
    assert error.value.component == "b" and error.value.time == pytest.approx(0.4)
    np.testing.assert_array_equal(error.value.result["b.mode_copy"], [3, 3, 1, 2, 3])


def test_enumerations_of_other_items_need_a_mapping_that_covers_them(fmus):
    with pytest.raises(ValueError, match=r"a\.mode has items of value \[1, 2, 3\], which are no "
                                         r"items of b\.mode_in"):
        simulate(pair(fmus, [("mode", "mode_in")], b="SignalsPhase"))
    with pytest.raises(ValueError, match=r"the item\(s\) \['off'\] of a\.mode have no item of "
                                         r"the same name in b\.mode_in"):
        simulate(pair(fmus, [Connection("a", "mode", "b", "mode_in",
                                        EnumerationMapping({"on": "on"}))], b="SignalsPhase"))
    mapped = Connection("a", "mode", "b", "mode_in", EnumerationMapping({"off": "idle"}))
    result = simulate(pair(fmus, [mapped], b="SignalsPhase"))
    names = {1: 5, 2: 6, 3: 7}  # off -> idle (5), on -> on (6), fault -> fault (7)
    np.testing.assert_array_equal(result["b.mode_copy"][1:],
                                  [names[m] for m in result["a.mode"][:-1]])
    by_value = Connection("a", "mode", "b", "mode_in", IntegerMapping({1: 7, 2: 5, 3: 6}))
    result = simulate(pair(fmus, [by_value], b="SignalsPhase"))
    np.testing.assert_array_equal(result["b.mode_copy"][1:],
                                  [{1: 7, 2: 5, 3: 6}[m] for m in result["a.mode"][:-1]])


# --- transformations -----------------------------------------------------------------------------

def _hand_written(ssp: Path, out: Path, replace: tuple[bytes, bytes]) -> Path:
    """``ssp`` with its SSD edited by ``replace`` (as a user's tool would have written it)."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, data.replace(*replace) if name.endswith(".ssd") else data)
    return out


def test_an_ssc_linear_transformation_is_applied_as_libcosim_applies_it(fmus, tmp_path):
    """The SSD says ``ssc:LinearTransformation factor="2" offset="1"`` (FMPy's reader looks for
    an ``ssd:`` one and leaves it out): b.x_in = 2 a.x + 1, libcosim's numbers."""
    plain = pack_ssp(pair(fmus, [("x", "x_in")]), tmp_path / "plain.ssp")
    ssp = _hand_written(plain, tmp_path / "linear.ssp", (
        b'endConnector="x_in"/>',
        b'endConnector="x_in"><ssc:LinearTransformation factor="2" offset="1"/>'
        b'</ssd:Connection>'))
    assert read_ssd(str(ssp)).system.connections[0].__dict__.get("linearTransformation") is None
    with unpacked(ssp) as folder:
        assert read_ssp(ssp, folder).connections[0].transformation == \
            LinearTransformation(2.0, 1.0)
    ours = simulate(ssp, record=["a.x", "b.x_copy"])
    theirs = simulate_libcosim(ssp, record=["a.x", "b.x_copy"])
    np.testing.assert_array_equal(ours["b.x_copy"], theirs["b.x_copy"])
    np.testing.assert_array_equal(ours["b.x_copy"][1:], 2.0 * ours["a.x"][:-1] + 1.0)
    built = pair(fmus, [Connection("a", "x", "b", "x_in", LinearTransformation(2.0, 1.0))])
    np.testing.assert_array_equal(simulate(built, record=["a.x", "b.x_copy"]).tolist(),
                                  ours.tolist())
    with unpacked(pack_ssp(built, tmp_path / "packed.ssp")) as folder:
        assert read_ssp(tmp_path / "packed.ssp", folder).connections == built.connections


def test_boolean_and_integer_mappings_are_applied(fmus, tmp_path):
    system = pair(fmus, [Connection("a", "flag", "b", "flag_in",
                                    BooleanMapping({True: False, False: True})),
                         Connection("a", "n", "b", "n_in", IntegerMapping({1: 10, 3: -1}))])
    result = simulate(pack_ssp(system, tmp_path / "maps.ssp"))
    np.testing.assert_array_equal(result["b.flag_copy"][1:], ~result["a.flag"][:-1])
    np.testing.assert_array_equal(result["b.n_copy"][1:], [0, 10, 2, -1, 4])


def test_a_transformation_on_ends_of_another_type_is_refused(fmus):
    for connection, message in (
            (Connection("a", "n", "b", "n_in", LinearTransformation(2.0)),
             "a LinearTransformation applies to Real ends, and a.n is an Integer"),
            (Connection("a", "x", "b", "x_in", BooleanMapping({True: False})),
             "a BooleanMappingTransformation applies to Boolean ends, and a.x is a Real"),
            (Connection("a", "n", "b", "n_in", EnumerationMapping({"on": "off"})),
             "a EnumerationMappingTransformation applies to Enumeration ends")):
        with pytest.raises(ValueError, match=re.escape(message)):
            simulate(pair(fmus, [connection]))


# --- units ---------------------------------------------------------------------------------------

def test_units_are_converted_or_refused(fmus):
    result = simulate(pair(fmus, [("x", "x_in")], b="SignalsMM"))  # m -> mm
    np.testing.assert_allclose(result["b.x_copy"][1:], 1000.0 * result["a.x"][:-1],
                               rtol=1e-15)
    with pytest.raises(ValueError, match=r"connection 'a\.x -> b\.x_in': a\.x and b\.x_in: 'm' "
                                         r"\(m\) cannot be converted to 's' \(s\)"):
        simulate(pair(fmus, [("x", "x_in")], b="SignalsS"))
    suppressed = Connection("a", "x", "b", "x_in", suppress_unit_conversion=True)
    result = simulate(pair(fmus, [suppressed], b="SignalsS"))
    np.testing.assert_array_equal(result["b.x_copy"][1:], result["a.x"][:-1])


def test_ssd_connector_units_are_converted_with_the_ssds_definitions(fmus, tmp_path):
    """The integrator and the gain declare no units; the SSD gives their connectors metres
    and millimetres."""
    system = System(
        "units", (Component("ramp", fmus["Integrator"], {"u": 1.0, "x0": 0.5},
                            connector_units={"x": "m"}),
                  Component("gain", fmus["Gain"], {"g": 1.0}, connector_units={"u": "mm"})),
        (Connection("ramp", "x", "gain", "u"),), stop_time=0.5, step_size=H,
        units=(METRE, MILLIMETRE))
    ssp = pack_ssp(system, tmp_path / "units.ssp")
    with unpacked(ssp) as folder:
        back = read_ssp(ssp, folder)
    assert back.units == system.units and back.component("gain").connector_units == {"u": "mm"}
    result = simulate(ssp)
    np.testing.assert_allclose(result["gain.y"][1:], 1000.0 * result["ramp.x"][:-1], rtol=1e-15)
    with pytest.raises(ValueError, match=r"the SSD gives 'b\.x_in' the unit 'mm', its FMU 'm'"):
        simulate(System("clash", (Component("a", fmus["Signals"]),
                                  Component("b", fmus["Signals"],
                                            connector_units={"x_in": "mm"})),
                        (Connection("a", "x", "b", "x_in"),), stop_time=0.5, step_size=H,
                        units=(MILLIMETRE,)))
    with pytest.raises(ValueError, match="which the system's units do not define"):
        System("undefined", (Component("a", fmus["Gain"], connector_units={"u": "mm"}),))


# --- parameters ----------------------------------------------------------------------------------

def test_parameter_bindings_of_the_system_are_applied_over_the_components(fmus, tmp_path):
    """``gain.g`` of the system's binding (SSP 1.0 5.3.1: over the component's), FMPy's reading;
    a binding with ``prefix="ramp."`` sets the ramp's ``x0``."""
    system = System("bound", (Component("ramp", fmus["Integrator"], {"u": 1.0, "x0": 0.5}),
                              Component("gain", fmus["Gain"], {"g": 1.0})),
                    (Connection("ramp", "x", "gain", "u"),), stop_time=0.5, step_size=H)
    bindings = (
        b'<ssd:ParameterBindings>'
        b'<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="s">'
        b'<ssv:Parameters><ssv:Parameter name="gain.g"><ssv:Real value="0.5"/></ssv:Parameter>'
        b'</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
        b'<ssd:ParameterBinding prefix="ramp."><ssd:ParameterValues>'
        b'<ssv:ParameterSet version="1.0" name="r"><ssv:Parameters>'
        b'<ssv:Parameter name="x0"><ssv:Real value="2.0"/></ssv:Parameter>'
        b'</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
        b'</ssd:ParameterBindings>')
    ssp = _hand_written(pack_ssp(system, tmp_path / "plain.ssp"), tmp_path / "bound.ssp",
                        (b'<ssd:System name="bound">', b'<ssd:System name="bound">' + bindings))
    fmpy_reads = read_ssd(str(ssp)).system.parameterBindings
    assert [p.name for b in fmpy_reads for s in b.parameterValues for p in s.parameters] == \
        ["gain.g", "x0"]
    result = simulate(ssp)
    assert result["ramp.x"][0] == 2.0
    np.testing.assert_allclose(result["gain.y"][1:], 0.5 * result["ramp.x"][:-1], rtol=1e-15)
    orphan = _hand_written(ssp, tmp_path / "orphan.ssp", (b'name="gain.g"', b'name="nobody.g"'))
    with pytest.raises(ValueError, match=r"parameter 'nobody\.g' of the system names no "
                                         "component"):
        simulate(orphan)


def test_a_parameter_given_in_another_unit_is_converted_or_refused(fmus, tmp_path):
    """An SSV Real with a unit (``ssv:Real unit="mm"``) reaches its variable (in metres)
    converted, through the SSD's unit definitions; one in seconds is refused."""
    system = System("p", (Component("a", fmus["Signals"], {"x_in": 1500.0}),), stop_time=0.5,
                    step_size=H, units=(MILLIMETRE,))
    plain = pack_ssp(system, tmp_path / "plain.ssp")
    ssp = _hand_written(plain, tmp_path / "mm.ssp", (b'<ssv:Real value="1500.0"/>',
                                                     b'<ssv:Real value="1500.0" unit="mm"/>'))
    assert simulate(ssp, record=["a.x_copy"])["a.x_copy"][0] == 1.5
    seconds = _hand_written(plain, tmp_path / "s.ssp", (b'<ssv:Real value="1500.0"/>',
                                                        b'<ssv:Real value="1500.0" unit="s"/>'))
    with pytest.raises(ValueError, match=r"component 'a': parameter 'x_in' in 's': the unit\(s\) "
                                         r"'s' have no definition"):
        simulate(seconds)


def test_parameters_that_cannot_be_set_are_refused(fmus, tmp_path):
    for parameters, message in (({"x": 1.0}, r"'a\.x' is a continuous output"),
                                ({"mode_in": "broken"}, "'broken' is no item of its enumeration"),
                                ({"n_in": 2**31}, r"expected an integer in \[-2147483648")):
        system = System("p", (Component("a", fmus["Signals"], parameters),), stop_time=0.5,
                        step_size=H)
        with pytest.raises(ValueError, match=message):
            simulate(system)
        with pytest.raises(ValueError, match=message):
            pack_ssp(system, tmp_path / "p.ssp")
    named = System("p", (Component("a", fmus["Signals"], {"mode_in": "fault"}),), stop_time=0.5,
                   step_size=H)
    assert simulate(named, record=["a.mode_copy"])["a.mode_copy"][0] == 3
    assert b'<ssv:Enumeration value="fault"/>' in zipfile.ZipFile(
        pack_ssp(named, tmp_path / "named.ssp")).read("SystemStructure.ssd")


# --- algebraic loops -----------------------------------------------------------------------------

def test_jacobi_algebraic_loops_keep_start_values_as_libcosim_and_are_reported(fmus, tmp_path):
    """A feedthrough pair, a.u starting at 1: libcosim alternates 1 and 0; a feedthrough fed
    back to itself, u starting at 2, stays at 2. Both loops are reported."""
    pairs = System("pair", (Component("a", fmus["Feedthrough"], {"u": 1.0}),
                            Component("b", fmus["Feedthrough"])),
                   (Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")),
                   stop_time=0.5, step_size=H)
    self_loop = System("self", (Component("a", fmus["Feedthrough"], {"u": 2.0}),),
                       (Connection("a", "y", "a", "u"),), stop_time=0.5, step_size=H)
    for system, column in ((pairs, [1.0, 0.0] * 3), (self_loop, [2.0] * 6)):
        ssp = pack_ssp(system, tmp_path / f"{system.name}.ssp")
        with pytest.warns(CosimWarning, match=r"algebraic loop .*a\.y -> .*: run under Jacobi"):
            ours = simulate(ssp)
        theirs = simulate_libcosim(ssp)
        for name in ours.dtype.names[1:]:
            np.testing.assert_array_equal(ours[name], theirs[name])
        np.testing.assert_array_equal(ours["a.y"], column)
        assert len(ours.warnings) == 1 and "algebraic loop" in ours.warnings[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no loop, no warning
        assert simulate(pair(fmus, [("x", "x_in")])).warnings == []


# --- the end of a run ----------------------------------------------------------------------------

@pytest.mark.parametrize("h", [1.0, 0.4])
def test_fmi2_discard_ends_the_run_as_fmpy_ends_it(fmus, steps, h):
    """ending2 answers fmi2Discard at t = 9 (as the Reference-FMUs' Stair): at the end of a
    step (h = 1) or inside one (h = 0.4, FMPy's last row at the last successful time)."""
    system = System("one", (Component("e", fmus["ending2"], {"end_time": 9.0}),),
                    stop_time=12.0, step_size=h)
    ours = simulate(system)
    theirs = simulate_fmu(str(fmus["ending2"]), stop_time=12.0, output_interval=h,
                          start_values={"end_time": 9.0})
    assert (ours.status, ours.ended_by, ours.last_successful_time) == ("ended", "e", 9.0)
    np.testing.assert_array_equal(ours["time"], theirs["time"])
    np.testing.assert_array_equal(ours["e.n"], theirs["n"])
    np.testing.assert_allclose(ours["e.x"], theirs["x"], rtol=1e-15)
    assert simulate(System("one", system.components, stop_time=8.0, step_size=h)).status == \
        "completed"


def test_a_discard_in_a_system_keeps_the_rows_every_fmu_reached(fmus, steps):
    for h, rows in ((1.0, 10), (0.4, 23)):  # to 9.0 (the step done), to 8.8 (9.0 inside one)
        system = System("two", (Component("e", fmus["ending2"], {"end_time": 9.0}),
                                Component("g", fmus["Gain"], {"g": 2.0})),
                        (Connection("e", "x", "g", "u"),), stop_time=12.0, step_size=h)
        result = simulate(system)
        assert result.status == "ended" and len(result) == rows
        np.testing.assert_allclose(result["g.y"][1:], 2.0 * result["e.x"][:-1], rtol=1e-15)
    integrator = System("i", (Component("i", fmus["Integrator"], {"u": 1.0, "discard_time": 0.45}),
                              Component("g", fmus["Gain"])),
                        (Connection("i", "x", "g", "u"),), stop_time=1.0, step_size=H)
    result = simulate(integrator)
    assert (result.status, result.ended_by, result.last_successful_time) == ("ended", "i", 0.5)
    assert len(result) == 6 and result.messages[-1].text == "discarding the step from t = 0.5"


def test_fmi3_discard_and_terminate_end_the_run(fmus):
    system = System("one", (Component("s", fmus["signals3"], {"terminate_time": 0.3}),),
                    stop_time=0.5, step_size=H)
    ours = simulate(system, record=["s.x", "s.n"])
    theirs = simulate_fmu(str(fmus["signals3"]), stop_time=0.5, output_interval=H,
                          output=["x", "n"], start_values={"terminate_time": 0.3})
    assert ours.tolist() == theirs.tolist() and ours.status == "ended"
    inside = simulate(System("one", (Component("s", fmus["signals3"], {"discard_time": 0.35}),),
                             stop_time=0.5, step_size=H), record=["s.x", "s.n"])
    assert inside.status == "ended" and inside.last_successful_time == 0.35
    np.testing.assert_array_equal(inside["time"][-2:], [3 * H, 0.35])
    np.testing.assert_array_equal(inside["s.x"][-1:], [0.35])


# --- FMI 3.0 -------------------------------------------------------------------------------------

def test_an_fmi3_fmu_alone_gives_fmpys_numbers(fmus):
    names = ["x", "n", "big", "flag", "mode", "x_copy", "f_copy", "small_copy", "n_copy"]
    ours = simulate(System("one", (Component("s", fmus["signals3"], {"gain": 0.5}),),
                           stop_time=1.0, step_size=H), record=[f"s.{n}" for n in names])
    theirs = simulate_fmu(str(fmus["signals3"]), stop_time=1.0, output_interval=H,
                          output=names, start_values={"gain": 0.5})
    for name in names:  # FMPy steps by (k + 1) h - k h: x = gain (t + h) in the last bits
        assert ours[f"s.{name}"].dtype == theirs[name].dtype, name
        np.testing.assert_allclose(ours[f"s.{name}"], theirs[name], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(ours["time"], theirs["time"])
    assert ours["s.big"][-1] == 2**64 - 11
    assert [m.text for m in ours.messages] == [f"step {k}" for k in range(1, 11)]


def test_every_fmi3_type_crosses_between_fmi3_fmus(fmus, tmp_path):
    links = [(o, i) for o, i in (("x", "x_in"), ("x_copy", "f_in"), ("n", "n_in"),
                                 ("small_copy", "small_in"), ("big", "big_in"),
                                 ("flag", "flag_in"), ("text", "text_in"), ("mode", "mode_in"))]
    system = pair(fmus, links, a="signals3", b="signals3")
    ssp = pack_ssp(system, tmp_path / "three.ssp")
    assert read_ssd(str(ssp)).name == "pair"  # FMPy's reader validates it against the schema
    result = simulate(ssp, algorithm="gauss-seidel")
    for out, copy in (("x", "x_copy"), ("n", "n_copy"), ("small_copy", "small_copy"),
                      ("big", "big_copy"), ("flag", "flag_copy"), ("text", "text_copy"),
                      ("mode", "mode_copy")):
        np.testing.assert_array_equal(result[f"b.{copy}"][1:], result[f"a.{out}"][1:])
    np.testing.assert_array_equal(result["b.f_copy"][1:], result["a.x_copy"][1:].astype(np.float32))
    assert result["b.big_copy"][-1] == 2**64 - 6


def test_fmi2_and_fmi3_fmus_in_one_system(fmus, tmp_path):
    links = [("x", "x_in"), ("n", "n_in"), ("flag", "flag_in"), ("text", "text_in"),
             ("mode", "mode_in"), Connection("b", "x", "a", "x_in"),
             Connection("b", "n", "a", "n_in"), Connection("b", "text", "a", "text_in")]
    system = pair(fmus, links, a="Signals", b="signals3")
    for algorithm in ("jacobi", "gauss-seidel"):
        result = simulate(pack_ssp(system, tmp_path / "mixed.ssp"), algorithm=algorithm)
        lag = int(algorithm == "jacobi")
        for out, copy in (("x", "x_copy"), ("n", "n_copy"), ("flag", "flag_copy"),
                          ("text", "text_copy"), ("mode", "mode_copy")):
            assert list(result[f"b.{copy}"][1 + lag:]) == list(result[f"a.{out}"][1:6 - lag])
        assert list(result["a.text_copy"][2:]) == list(result["b.text"][1:-1])
    assert result.dtype["b.mode_copy"] == np.int64 and result.dtype["a.mode_copy"] == np.int32


def test_an_integer_too_large_for_its_input_stops_the_run_naming_it(fmus):
    system = pair(fmus, [("n", "small_in")], b="signals3", stop=1.3)
    system = System("narrow", system.components, system.connections, stop_time=1.3,
                    step_size=0.01)
    message = r"connection 'a\.n -> b\.small_in': 128 cannot reach b\.small_in, which takes " \
        r"values in \[-128, 127\]"
    with pytest.raises(CosimError, match=message) as error:
        simulate(system)
    assert error.value.time == pytest.approx(1.28) and len(error.value.result) == 129


def test_pack_ssp_writes_fmi3_parameters_in_ssp_types_or_refuses_them(fmus, tmp_path):
    """A UInt64 start value within SSP 1.0's 32-bit ssv:Integer is packed and read back; one
    beyond it runs (the master sets it as a UInt64) but is not packed."""
    small = System("p", (Component("s", fmus["signals3"], {"big_in": 7, "gain": 2.0}),),
                   stop_time=0.2, step_size=H)
    ssp = pack_ssp(small, tmp_path / "small.ssp")
    with unpacked(ssp) as folder:
        assert read_ssp(ssp, folder).component("s").parameters == {"big_in": 7, "gain": 2.0}
    assert simulate(ssp, record=["s.big_copy"])["s.big_copy"][-1] == 7
    large = System("p", (Component("s", fmus["signals3"], {"big_in": 2**40}),), stop_time=0.2,
                   step_size=H)
    assert simulate(large, record=["s.big_copy"])["s.big_copy"][-1] == 2**40
    with pytest.raises(ValueError, match=r"big_in: 1099511627776 does not fit SSP 1\.0's "
                                         "32-bit ssv:Integer"):
        pack_ssp(large, tmp_path / "large.ssp")


def test_an_fmi3_fmu_without_a_binary_for_this_platform_is_named(fmus, tmp_path):
    broken = tmp_path / "nobinary.fmu"
    with zipfile.ZipFile(fmus["signals3"]) as src, zipfile.ZipFile(broken, "w") as dst:
        dst.writestr("modelDescription.xml", src.read("modelDescription.xml"))
    with pytest.raises(ValueError, match=r"component 's': .*nobinary\.fmu \(FMI 3\.0\) has no "
                                         r"binary for this platform"):
        simulate(System("one", (Component("s", broken),), stop_time=0.5, step_size=H))


# --- SSP archives --------------------------------------------------------------------------------

def test_pack_ssp_writes_enumeration_connectors_that_read_back(fmus, tmp_path):
    system = pair(fmus, [("mode", "mode_in")], b="SignalsPhase", values={"a": {"mode_in": 3}})
    system = System("enum", system.components, (Connection(
        "a", "mode", "b", "mode_in", EnumerationMapping({"off": "idle"})),), stop_time=0.5,
        step_size=H)
    ssp = pack_ssp(system, tmp_path / "enum.ssp")
    document = zipfile.ZipFile(ssp).read("SystemStructure.ssd")
    assert b'<ssc:Enumeration name="Mode"/>' in document
    assert b'<ssc:Enumeration name="b.Mode"/>' in document  # the same name, other items
    with unpacked(ssp) as folder:
        assert read_ssp(ssp, folder).connections == system.connections
    np.testing.assert_array_equal(simulate(ssp).tolist(), simulate(system).tolist())
    with pytest.raises(ValueError, match="libcosim cannot run Enumeration connectors"):
        simulate_libcosim(ssp)


def test_pack_ssp_refuses_connections_that_end_on_parameters(fmus, tmp_path):
    system = System("p", (Component("a", fmus["Signals"]), Component("b", fmus["Gain"])),
                    (Connection("a", "x", "b", "g"),), stop_time=0.5, step_size=H)
    for run in (simulate, lambda s: pack_ssp(s, tmp_path / "p.ssp")):
        with pytest.raises(ValueError, match=r"'a\.x -> b\.g' must go from an output to an "
                                             "input, not from output to parameter"):
            run(system)


# --- inputs from outside, messages, stop time ----------------------------------------------------

def _signals(times, **columns) -> np.ndarray:
    dtype = [("time", float)] + [(n, np.asarray(v).dtype) for n, v in columns.items()]
    table = np.zeros(len(times), dtype=dtype)
    table["time"] = times
    for name, values in columns.items():
        table[name] = values
    return table


def test_external_inputs_are_applied_as_fmpys_simulate_fmu_applies_them(fmus, steps):
    ramp = _signals([0.0, 0.3, 0.3, 1.0], u=[0.0, 3.0, -1.0, 2.5])
    ours = simulate(System("one", (Component("i", fmus["Integrator"]),), stop_time=1.0,
                           step_size=H), input=_signals(ramp["time"], **{"i.u": ramp["u"]}))
    theirs = simulate_fmu(str(fmus["Integrator"]), stop_time=1.0, output_interval=H, input=ramp)
    # FMPy's communication times t_k are (k - 1) h + h, not k h: u(t_k) in the last bits
    np.testing.assert_allclose(ours["i.x"], theirs["x"], rtol=1e-15, atol=0)
    assert not np.array_equal(ours["i.x"], simulate(System("zero", (
        Component("i", fmus["Integrator"]),), stop_time=1.0, step_size=H))["i.x"])
    flags = _signals([0.0, 0.25], **{"b.flag_in": [False, True], "b.n_in": [3, 4]})
    result = simulate(pair(fmus, [("x", "x_in")]), input=flags)
    assert list(result["b.flag_copy"]) == [False, False, False, False, True, True]
    assert list(result["b.n_copy"]) == [3, 3, 3, 3, 4, 4]
    for columns, message in (({"b.x_in": [0.0, 1.0]}, "'b.x_in' is connected already"),
                             ({"b.text_in": ["a", "b"]}, "'b.text_in' is a String, which "
                                                         "FMPy's Input does not set"),
                             ({"a.x": [0.0, 1.0]}, "'a.x' is no input nor tunable parameter"),
                             ({"c.u": [0.0, 1.0]}, "'c.u' names no component")):
        with pytest.raises(ValueError, match=re.escape(message)):
            simulate(pair(fmus, [("x", "x_in")]), input=_signals([0.0, 1.0], **columns))


def test_the_logger_sees_every_message_and_the_result_keeps_them(fmus):
    seen = []
    system = pair(fmus, [("x", "x_in")], a="signals3", b="signals3", stop=0.3)
    result = simulate(system, logger=seen.append)
    assert seen == result.messages and len(seen) == 6
    assert {(m.component, m.category) for m in seen} == {("a", "logEvents"), ("b", "logEvents")}

    def broken(message):
        raise RuntimeError("no disk")

    result = simulate(system, logger=broken)
    assert result.status == "completed" and len(result.messages) == 6
    assert result.warnings == ["the logger raised RuntimeError: no disk; it was not called "
                               "again"]


def test_every_fmu_is_given_the_stop_time(fmus, monkeypatch):
    calls: list[str] = []
    for name, kind in (("FMU2Slave", FMU2Slave), ("FMU3Slave", FMU3Slave)):
        def logged(*args, kind=kind, **kwargs):
            return kind(*args, fmiCallLogger=calls.append, **kwargs)
        monkeypatch.setattr(slaves, name, logged)
    simulate(pair(fmus, [("x", "x_in")], b="signals3", stop=0.7))
    assert any(c.startswith("fmi2SetupExperiment(") and "stopTimeDefined=1, stopTime=0.7"
               in c for c in calls), calls
    assert any(c.startswith("fmi3EnterInitializationMode(") and
               "stopTimeDefined=True, stopTime=0.7" in c for c in calls), calls
