"""Exported Allocator FMUs, loaded through FMPy's FMU2Slave: any size n x m (n > m included)
and every example vehicle, step for step against the library's adaptive allocator; a closed
loop that identifies a lost actuator; the estimate's guard against a silent or absurd y."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from test_fmus import FMI_WARNING, Instance, last_status

from pan_fmu.adaptation.delay import MAX_AUTO_DELAY
from pan_fmu.adaptation.estimation import RLSSettings
from pan_fmu.adaptation.measurement import PLAUSIBLE_FACTOR, GuardedAllocator, MeasurementGate
from pan_fmu.build import VEHICLES_DIR
from pan_fmu.fmi.build import compile_front
from pan_fmu.fmi.export import export_allocator
from pan_fmu.vehicle import load_vehicle, parse_vehicle

#: (n, m) swept: the required sizes, a tall B (n > m) and the smallest
SIZES = [(1, 2), (2, 4), (3, 7), (4, 8), (6, 16), (3, 2), (1, 1)]
EXAMPLES = ["hexacopter.toml", "drillship.toml", "admire.toml", "harv.toml", "octocopter.toml"]
H = 0.1


def random_vehicle(n: int, m: int) -> dict:
    """A vehicle file's contents: random B (seeded by the size), asymmetric bounds, units."""
    rng = np.random.default_rng(10 * n + m)
    return {
        "name": f"Random_n{n}m{m}", "B": rng.normal(size=(n, m)).tolist(),
        "umin": (-rng.uniform(1.0, 2.0, m)).tolist(), "umax": rng.uniform(1.0, 2.0, m).tolist(),
        "virtual": {"units": "N"}, "actuators": {"units": "rad/s"},
        "allocator": {"excitation": 0.1, "excitation_period": 2.0},
        "experiment": {"stop_time": 60.0, "step": H},
    }


_BUILT: dict[str, object] = {}


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """Export (once per worker) the vehicle of a size or of an example file; return
    (vehicle, FMU path)."""
    out = tmp_path_factory.mktemp("exported")
    front = compile_front(out)

    def exported(case):
        if case not in _BUILT:
            vehicle = (load_vehicle(VEHICLES_DIR / case) if isinstance(case, str)
                       else parse_vehicle(random_vehicle(*case)))
            _BUILT[case] = (vehicle, export_allocator(vehicle, out, front))
        return _BUILT[case]

    return exported


def names(base: str, *shape: int) -> list[str]:
    if len(shape) == 1:
        return [f"{base}[{i + 1}]" for i in range(shape[0])]
    return [f"{base}[{i + 1},{j + 1}]" for i in range(shape[0]) for j in range(shape[1])]


@pytest.mark.parametrize("case", SIZES + EXAMPLES, ids=[f"{n}x{m}" for n, m in SIZES] + EXAMPLES)
def test_exported_fmu_matches_the_library_step_for_step(export, case):
    vehicle, path = export(case)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    kinds = {v.name: v.causality for v in md.modelVariables}
    n, m = vehicle.n, vehicle.m
    assert [k for k in kinds if kinds[k] == "input"] == names("v", n) + names("y", n) + ["psi"]
    assert [k for k in kinds if kinds[k] == "output"] == (
        names("u", m) + names("w_hat", m) + ["status", "iterations"] + names("s_hat", m)
        + ["delay"])
    assert set(names("B", n, m) + names("umin", m) + names("w0", m)
               + ["method", "adaptive", "rls_memory", "rls_forgetting", "rls_estimator",
                  "excitation", "measurement_delay"]
               ) <= set(kinds)
    assert ("rate_limit[1]" in kinds) == (vehicle.rate_limit is not None)

    library = vehicle.make_allocator()
    fmu = Instance(path)
    fmu.start()
    step = vehicle.experiment.step
    rng = np.random.default_rng(0)
    w = rng.uniform(0.3, 1.0, m)  # the plant's effectiveness, unknown to both
    scale = np.abs(vehicle.B) @ np.maximum(-vehicle.umin, vehicle.umax) * 0.3
    u = np.zeros(m)
    worst = 0.0
    for k in range(40):
        v = rng.normal(0.0, 1.0, n) * scale
        y = vehicle.B @ (w * u)  # the force of the last command
        expected = library.step(k * step, step, v, y)
        fmu.step(k * step, step, v=v, y=y)
        got = [fmu.get(name) for name in expected._fields]
        for a, b in zip(got, expected, strict=True):
            worst = max(worst, float(np.max(np.abs(a - b))))
        assert np.all(expected.u >= vehicle.umin) and np.all(expected.u <= vehicle.umax)
        u = expected.u
    fmu.close()
    assert worst <= 1e-12
    assert not np.allclose(library.w_hat, vehicle.w0) or not vehicle.adaptive  # RLS at work


def test_units_and_names_reach_the_model_description(export):
    _, path = export("admire.toml")
    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert variables["v[2]"].unit == "rad/s2" and variables["u[4]"].unit == "rad"
    assert variables["B[2,1]"].unit == "1/s2" and variables["rate_limit[1]"].unit == "rad/s"
    assert units["rad/s2"].rad == 1 and units["rad/s2"].s == -2
    assert "pitch" in variables["v[2]"].description
    assert "rudder" in variables["u[4]"].description
    assert md.defaultExperiment.stepSize == "0.02"
    _, path = export((2, 4))
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    assert variables["B[1,1]"].unit == "N/(rad/s)"
    assert variables["y[1]"].description == "achieved virtual control from the observer"


def linear_plant_loop(fmu: Instance, vehicle, steps: int, fault_at: float, lost: int,
                      t0: float = 0.0):
    """Close the loop from ``t0``: x' = B diag(w) u per axis (a pure integrator), v = -(x - r),
    y the force of the last step; actuator ``lost`` loses all effect at ``fault_at``."""
    n, m = vehicle.n, vehicle.m
    x, w, u = np.zeros(n), np.ones(m), fmu.get("u")
    for k in range(steps):
        t = t0 + k * H
        if t >= fault_at:
            w[lost] = 0.0
        r = np.array([np.sign(np.sin(np.pi * t / 10)), 0.5 * np.sign(np.cos(np.pi * t / 7)),
                      -0.5])[:n]
        y = vehicle.B @ (w * u)
        x = x + H * y
        fmu.step(t, H, v=-(x - r), y=y)
        u = fmu.get("u")
        assert np.all(u >= vehicle.umin) and np.all(u <= vehicle.umax)
    return fmu.get("w_hat")


@pytest.mark.slow
def test_closed_loop_with_a_linear_plant_identifies_a_lost_actuator(export):
    vehicle, path = export((3, 7))
    fmu = Instance(path)
    fmu.start()
    w_hat = linear_plant_loop(fmu, vehicle, steps=500, fault_at=10.0, lost=2)
    fmu.close()
    assert w_hat[2] < 0.05
    assert np.all(np.delete(w_hat, 2) > 0.85)


def test_unconnected_y_freezes_the_estimate_with_one_warning(export):
    vehicle, path = export((3, 7))
    plain = vehicle.make_allocator(measurement_delay=1)  # no gate, the delay given
    found = vehicle.make_allocator()  # no gate, the delay to be found
    fmu = Instance(path)
    fmu.start()
    v = 0.3 * vehicle.B[:, 0]
    statuses = []
    for k in range(60):
        plain.step(k * H, H, v, np.zeros(3))
        found.step(k * H, H, v, np.zeros(3))
        fmu.step(k * H, H, v=v)  # y is never set: it stays 0
        statuses.append(last_status(fmu, "fmi2DoStep"))
    assert np.array_equal(fmu.get("w_hat"), vehicle.w0)  # frozen at w0
    assert np.all(fmu.get("status") == 0)
    # one warning, as soon as y is paired with a command other than zero: while the delay is
    # being found, y = 0 may still be the force of the zero command before the first output
    first = statuses.index("WARNING")
    assert first <= MAX_AUTO_DELAY + 1 and statuses[first + 1:] == ["OK"] * (59 - first)
    silent = [text for status, text in fmu.log if "y is silent" in text]
    assert len(silent) == 1 and f"t = {first * H:g} s" in silent[0]
    assert plain.w_hat.min() < 0.1  # what the estimator alone learns from such a y
    # a y that never changes confirms no delay: the estimator waits, as it does behind the gate
    assert np.array_equal(found.w_hat, vehicle.w0) and not found.detector.confirmed
    # y connected: the estimation resumes and finds the lost actuator
    w_hat = linear_plant_loop(fmu, vehicle, steps=500, fault_at=0.0, lost=2, t0=6.0)
    fmu.close()
    assert w_hat[2] < 0.1


def test_a_huge_y_keeps_the_estimate_finite_and_it_recovers(export):
    vehicle, path = export((3, 7))
    plain = vehicle.make_allocator(rls=RLSSettings("paper"))  # an estimator the y throws off
    fmu = Instance(path)
    fmu.start()
    rng = np.random.default_rng(3)
    w = np.ones(7)
    w[4] = 0.4
    u_fmu = u_plain = np.zeros(7)
    for k in range(300):
        v = rng.normal(0.0, 0.5, 3)
        y_fmu, y_plain = vehicle.B @ (w * u_fmu), vehicle.B @ (w * u_plain)
        if k == 100:
            y_fmu = y_plain = np.full(3, 1e308)
            before = fmu.get("w_hat")
        with np.errstate(all="ignore"):  # the overflow the guard is there for
            plain.step(k * H, H, v, y_plain)
        fmu.step(k * H, H, v=v, y=y_fmu)
        u_fmu, u_plain, w_hat = fmu.get("u"), plain.outputs.u, fmu.get("w_hat")
        assert np.all(np.isfinite(w_hat)) and np.all(np.isfinite(u_fmu))  # never NaN
        assert np.all(u_fmu >= vehicle.umin) and np.all(u_fmu <= vehicle.umax)
        if k == 100:
            assert np.array_equal(w_hat, before)
            assert last_status(fmu, "fmi2DoStep") == "WARNING"
            assert fmu.log[-1][0] == FMI_WARNING and "beyond" in fmu.log[-1][1]
    fmu.close()
    # the paper's estimator alone is thrown off by that one y (NaN for good on some B, here far
    # off; the stabilised one skips an error that overflows)
    assert not np.all(np.isfinite(plain.w_hat)) or np.max(np.abs(plain.w_hat - w)) > 0.3
    assert abs(w_hat[4] - 0.4) < 0.05 and np.all(np.abs(np.delete(w_hat, 4) - 1.0) < 0.1)


def test_measurement_gate_verdicts_and_the_guarded_allocator_elsewhere_unchanged():
    gate = MeasurementGate([[1.0, 2.0], [0.0, 1.0]], [-1.0, -2.0], [1.0, 1.0])
    assert gate.bound == PLAUSIBLE_FACTOR * 5.0
    assert gate.verdict([0.0, 0.0], [0.0, 0.0]) is None  # no command, nothing to learn anyway
    assert gate.verdict([0.1, 0.0], [0.0, 0.0]) == "silent"
    assert gate.verdict([0.1, 0.0], [0.0, 1e-12]) is None
    assert gate.verdict([0.1, 0.0], [5001.0, 0.0]) == "implausible"
    assert gate.verdict([0.1, 0.0], [np.nan, 0.0]) is None  # the estimator skips it
    vehicle = parse_vehicle(random_vehicle(2, 4))
    settings = dict(rls=vehicle.rls, excitation=0.1, w0=vehicle.w0)
    plain = vehicle.make_allocator()
    guarded = GuardedAllocator(vehicle.B, vehicle.umin, vehicle.umax, **settings)
    rng = np.random.default_rng(5)
    for k in range(50):
        v, y = rng.normal(size=2), rng.normal(size=2)
        a, b = plain.step(k * H, H, v, y), guarded.step(k * H, H, v, y)
        assert np.array_equal(a.u, b.u) and np.array_equal(a.w_hat, b.w_hat)
    assert guarded.notices == []


@pytest.mark.parametrize("delay", [1, 2])
def test_the_octocopters_fmu_holds_w_and_finds_the_delay_with_its_defaults(export, delay):
    """FMPy drives the exported octocopter as a user would, every setting its default: exact
    y, the force of the command output ``delay`` calls earlier, centre + sine demands at 100 Hz.
    (With the paper's RLS the estimate left 1 within 3 s.) The FMU reports the delay it found."""
    vehicle, path = export("octocopter.toml")
    fmu = Instance(path)
    fmu.start()
    assert fmu.get("measurement_delay")[0] == 0  # found from the data, the default
    B, step = vehicle.B, vehicle.experiment.step
    centre = B @ np.full(8, 0.5)
    amplitude = np.array([10.0, 2.0, 2.0, 0.1])
    commands = [np.zeros(8)] * delay
    for k in range(600):
        t = k * step
        v = centre + amplitude * np.sin(2 * np.pi * np.array([0.3, 0.5, 0.7, 0.9]) * t)
        fmu.step(t, step, v=v, y=B @ commands[-delay])
        commands = [*commands[1:], fmu.get("u")]
    assert np.max(np.abs(fmu.get("w_hat") - 1.0)) < 1e-9
    assert fmu.get("delay")[0] == delay
    fmu.close()
