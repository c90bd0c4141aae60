"""The plants, observers, controllers and fault schedules of the closed loop (pan_fmu, no FMI)."""

from __future__ import annotations

import pickle

import control
import numpy as np
import pytest
from scipy.linalg import expm

from pan_fmu.blocks import variables
from pan_fmu.control.positioning import DPController, paper_reference
from pan_fmu.control.scalar import ScalarController, SquareWave
from pan_fmu.loop import simulate_loop
from pan_fmu.plants import scalar as scalar_plants
from pan_fmu.plants.faults import FaultEvent, FaultSchedule, scalar_faults, vessel_faults
from pan_fmu.plants.scalar import ScalarObserver, ScalarPlant, zoh
from pan_fmu.plants.vessel import (
    B_VESSEL,
    M_VESSEL,
    BisScaling,
    SupplyVessel,
    VesselObserver,
    coriolis,
    rotation,
)
from pan_fmu.scenarios import ScalarScenario, VesselScenario

RNG = np.random.default_rng(20161)


# ------------------------------------------------------------------------------------ faults
def test_paper_fault_schedules():
    faults = scalar_faults()
    assert faults.effectiveness(179.999).tolist() == [1, 1, 1]
    assert faults.effectiveness(180.0).tolist() == [1, 1, 0]
    assert faults.effectiveness(320.0).tolist() == [1, 0.5, 0]
    vessel = vessel_faults()
    assert vessel.effectiveness(61.2).tolist() == [1] * 6
    assert vessel.effectiveness(61.3).tolist() == [1, 0, 0.5, 1, 1, 1]


def test_stuck_and_loss_events_combine():
    faults = FaultSchedule.from_events(
        3, [FaultEvent(5.0, 0, 0.5), FaultEvent(10.0, 2, 1.0, stuck_at=-2.0)]
    )
    u = np.array([1.0, 1.0, 1.0])
    assert faults.applied(1.0, u).tolist() == [1.0, 1.0, 1.0]
    assert faults.applied(6.0, u).tolist() == [0.5, 1.0, 1.0]
    assert faults.applied(11.0, u).tolist() == [0.5, 1.0, -2.0]
    assert faults.effectiveness(11.0).tolist() == [0.5, 1.0, 1.0]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"times": [2.0, 1.0], "effectiveness": [[1.0], [1.0]]}, "times"),
        ({"times": [1.0], "effectiveness": [[1.5]]}, "effectiveness"),
        ({"times": [1.0], "effectiveness": [[1.0, 1.0]], "stuck": [[1.0]]}, "stuck"),
    ],
)
def test_fault_schedule_rejects_bad_tables(kwargs, name):
    with pytest.raises(ValueError, match=name):
        FaultSchedule(**kwargs)


# ------------------------------------------------------------------------------------ scalar
def test_scalar_plant_is_the_exact_zoh_of_the_state_space():
    plant = ScalarPlant(x0=0.7, faults=FaultSchedule.healthy(3))
    assert control.poles(plant.system) == pytest.approx([1.2])
    u = np.array([0.3, -1.0, 2.0])
    x = plant.step(0.0, 0.25, u).x
    exact = np.exp(1.2 * 0.25) * 0.7 + (np.exp(1.2 * 0.25) - 1.0) / 1.2 * u.sum()
    assert x == pytest.approx(exact, rel=1e-13)


@pytest.mark.parametrize("h", [0.1, 0.05, 1.0, 0.2785, 0.1 + 3e-17, 1e-9, 1e-14])
@pytest.mark.parametrize("A", [1.2, -0.7, 0.0])
def test_zoh_is_python_controls_c2d(A, h):
    """The closed form against the matrix exponential python-control's c2d takes (SciPy's
    expm), on the scenario's steps and on the short pieces a fault instant cuts off."""
    system = control.ss(A, np.ones((1, 3)), 1.0, 0.0)
    discrete = control.c2d(system, h, method="zoh")
    Ad, Bd = zoh(A, np.ones(3), h)
    assert Ad == pytest.approx(discrete.A[0, 0], rel=1e-14)
    assert Bd == pytest.approx(discrete.B.ravel(), rel=1e-14)


def test_scalar_plant_splits_steps_at_faults():
    """One step of 1 s across the fault at 180 s equals ten steps of 0.1 s."""
    u = np.array([1.0, 2.0, 3.0])
    coarse, fine = ScalarPlant(x0=1.0), ScalarPlant(x0=1.0)
    coarse.x = fine.x = 1.0
    coarse.step(179.55, 1.0, u)
    for k in range(10):
        fine.step(179.55 + 0.1 * k, 0.1, u)
    assert coarse.x == pytest.approx(fine.x, rel=1e-12)


def test_scalar_observer_recovers_the_achieved_force_exactly():
    """Across the fault at 180 s, y equals B W u of each step (W changes on the grid)."""
    plant, observer = ScalarPlant(x0=0.3), ScalarObserver(x0=0.3)
    plant.t = 178.0
    for k in range(40):
        t = 178.0 + 0.1 * k
        u = RNG.uniform(-5, 5, 3)
        x = plant.step(t, 0.1, u).x
        y = observer.step(t, 0.1, x, u).y[0]
        assert y == pytest.approx(float(plant.faults.effectiveness(t + 1e-9) @ u), abs=1e-9)


def controller_gain(controller_of, point, size, *args):
    """The matrix ``dv/dx`` of a linear control law, column by column from fresh blocks."""
    base = controller_of().step(0.0, 0.1, *point, *args).v
    columns = []
    for k in range(size):
        moved = [np.array(p, dtype=float).copy() for p in point]
        flat = np.concatenate([np.atleast_1d(p) for p in moved])
        flat[k] += 1.0
        parts = np.split(flat, np.cumsum([np.size(p) for p in moved])[:-1])
        columns.append(controller_of().step(0.0, 0.1, *parts, *args).v - base)
    return np.column_stack(columns)


def test_scalar_closed_loop_poles():
    """Continuous pole A + K = -1 of the scenario's plant and controller blocks; the sampled
    loop pole, by python-control, is inside |z| < 1."""
    scenario = ScalarScenario()
    (A,) = control.poles(scenario.make_plant().system).real
    (K,) = controller_gain(scenario.make_controller, [[2.0]], 1).ravel()  # x = r at t = 0
    assert (A, K) == pytest.approx((1.2, -2.2))  # the paper's plant (46) and gain
    h = scenario.step
    continuous = control.feedback(control.ss(A, 1.0, 1.0, 0.0), -K)
    assert control.poles(continuous) == pytest.approx([-1.0])
    Ad, Bd = zoh(A, np.ones(1), h)
    sampled = control.feedback(control.ss(Ad, Bd, 1.0, 0.0, h), -K)
    (pole,) = control.poles(sampled)
    assert pole == pytest.approx(Ad + Bd[0] * K) and abs(pole) < 1.0


def test_scalar_controller_feedforward_and_reference():
    ctrl = ScalarController(reference=SquareWave(2.0, 70.0))
    assert ctrl.outputs.v.tolist() == [0.0]
    v = ctrl.step(0.0, 0.1, 2.0).v[0]
    assert v == pytest.approx(-1.2 * 2.0)  # x = r: only the feed-forward holds it
    assert SquareWave(2.0, 70.0)(40.0) == -2.0


# ------------------------------------------------------------------------------------ vessel
def test_bis_scaling_units_and_time_scale():
    bis = BisScaling()
    assert bis.time == pytest.approx(np.sqrt(76.2 / 9.81))
    assert 0.2785 / bis.time == pytest.approx(0.1, abs=2e-4)  # the paper's Ts is 0.1 bis
    assert 557.0 / bis.time == pytest.approx(200.0, rel=2e-3)
    assert bis.eta_to_si(np.array([2.0, 0.0, np.pi])).tolist() == [152.4, 0.0, np.pi]
    speed = np.sqrt(9.81 * 76.2)
    assert bis.nu_to_si(np.ones(3)) == pytest.approx([speed, speed, np.sqrt(9.81 / 76.2)])
    with pytest.raises(ValueError, match="L"):
        BisScaling(L=-1.0)


def test_coriolis_is_the_printed_matrix_and_skew():
    nu = np.array([0.3, -0.2, 0.05])
    C = coriolis(M_VESSEL, nu)
    printed = np.array(
        [
            [0, 0, -1.8902 * nu[1] + 0.0744 * nu[2]],
            [0, 0, 1.1274 * nu[0]],
            [1.8902 * nu[1] - 0.0744 * nu[2], -1.1274 * nu[0], 0],
        ]
    )
    assert C == pytest.approx(printed)
    assert C + C.T == pytest.approx(np.zeros((3, 3)))
    assert rotation(0.4).T @ rotation(0.4) == pytest.approx(np.eye(3))


def test_vessel_coasts_down_without_thrust_or_current():
    vessel = SupplyVessel(nu0=(0.1, 0.05, 0.01), bias_gain=0.0)
    energy = [0.5 * vessel.nu @ M_VESSEL @ vessel.nu]
    for k in range(50):
        vessel.step(0.2785 * k, 0.2785, np.zeros(6))
        energy.append(0.5 * vessel.nu @ M_VESSEL @ vessel.nu)
    assert np.all(np.diff(energy) < 0.0)


def test_vessel_rk4_converges_with_substeps():
    u = np.array([1.0, 0.5, -0.3, 0.2, 0.8, -1.0])
    runs = {}
    for substeps in (1, 2, 16):
        vessel = SupplyVessel(seed=4, substeps=substeps)
        for k in range(200):
            vessel.step(0.2785 * k, 0.2785, u)
        runs[substeps] = vessel.state
    err1 = np.abs(runs[1] - runs[16]).max()
    err2 = np.abs(runs[2] - runs[16]).max()
    assert err1 < 1e-4 * np.abs(runs[16]).max()
    assert err2 < err1 / 8.0  # fourth order


def test_vessel_seed_gives_the_same_current_bit_for_bit():
    def bias(seed):
        vessel = SupplyVessel(seed=seed)
        for k in range(100):
            vessel.step(0.2785 * k, 0.2785, np.zeros(6))
        return vessel.bias

    assert np.array_equal(bias(7), bias(7))
    assert not np.allclose(bias(7), bias(8))


def test_vessel_observer_error_is_the_current():
    """Without current y = B W u to the quadrature error; with it, y - B W u = k_b J^T b."""
    u_seq = RNG.uniform(-1, 1, (300, 6))
    for gain in (0.0, 1e-3):
        vessel = SupplyVessel(bias_gain=gain, seed=3, faults=FaultSchedule.healthy(6))
        observer = VesselObserver()
        errors, currents = [], []
        for k, u in enumerate(u_seq):
            t = 0.2785 * k
            b0, psi0 = vessel.bias, vessel.eta[2]
            out = vessel.step(t, 0.2785, u)
            y = observer.step(t, 0.2785, out.eta, out.nu, u).y
            errors.append(y - B_VESSEL @ (vessel.faults.effectiveness(t) * u))
            current = rotation(psi0).T @ b0 + rotation(out.eta[2]).T @ vessel.bias
            currents.append(0.1 * current)
        errors, currents = np.array(errors), np.array(currents)
        scale = np.abs(B_VESSEL).max()
        assert np.abs(errors - currents).max() < 1e-3 * scale
        if gain:
            assert np.abs(errors).max() > 0.05 * scale  # the current is there, and large


def test_dp_closed_loop_poles_are_stable():
    """Linearised at rest (heading 0, V achieved): eta' = nu, M nu' = -D nu + v(eta, nu), with
    the scenario's M, D and the gains of its controller block, (57)."""
    scenario = VesselScenario()
    target = scenario.reference(0.0)
    gain = controller_gain(scenario.make_controller, [target, np.zeros(3)], 6)
    K_eta_part, K_v_part = gain[:, :3], gain[:, 3:]
    assert K_v_part == pytest.approx(-0.75 * np.eye(3))  # (57): K_v = 0.75 I, K_eta = 0.063 I
    assert K_eta_part == pytest.approx(-0.75 * 0.063 * np.eye(3))
    M_inv = np.linalg.inv(scenario.M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)],
                  [M_inv @ K_eta_part, M_inv @ (K_v_part - scenario.D)]])
    poles = control.poles(control.ss(A, np.zeros((6, 1)), np.eye(6), 0.0))
    assert np.all(poles.real < 0.0)


def test_dp_controller_law_57():
    ctrl = DPController()
    eta, nu = np.array([1.0, 0.5, 0.3]), np.array([0.1, 0.0, 0.01])
    v = ctrl.step(100.0, 0.2785, eta, nu).v
    expected = 0.75 * (rotation(0.3).T @ (0.063 * (np.array([2.0, 0.0, 0.0]) - eta)) - nu)
    assert v == pytest.approx(expected)
    assert paper_reference()(279.0).tolist() == [2.0, 2.0, np.pi]


# ------------------------------------------------------------------------------------ blocks
@pytest.mark.parametrize(
    ("block", "args", "name"),
    [
        (ScalarPlant(), (0.0, 0.1, [1.0, np.nan, 0.0]), "u"),
        (ScalarPlant(), (0.0, -0.1, [1.0, 1.0, 1.0]), "h"),
        (SupplyVessel(), (0.0, 0.2785, np.ones(5)), "u"),
        (VesselObserver(), (0.0, 0.2785, np.zeros(3), [np.inf, 0, 0], np.zeros(6)), "nu"),
        (DPController(), (np.nan, 0.2785, np.zeros(3), np.zeros(3)), "t"),
    ],
)
def test_blocks_reject_bad_inputs_naming_them(block, args, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        block.step(*args)


def test_blocks_pickle_mid_run_and_continue_identically():
    vessel = SupplyVessel(seed=5)
    vessel.step(0.0, 0.2785, np.ones(6))
    copy = pickle.loads(pickle.dumps(vessel))
    a = vessel.step(0.2785, 0.2785, np.ones(6))
    b = copy.step(0.2785, 0.2785, np.ones(6))
    assert variables(a) == variables(b)
    assert list(variables(ScalarPlant(x0=2.0).outputs)) == ["x", "w[1]", "w[2]", "w[3]"]


def _exponential_hold(A: float, B: np.ndarray, h: float) -> tuple[float, np.ndarray]:
    """The hold as the exponential of the augmented matrix by SciPy's expm, as c2d takes it."""
    B = np.reshape(np.asarray(B, dtype=float), -1)
    augmented = np.zeros((B.size + 1, B.size + 1))
    augmented[0, 0], augmented[0, 1:] = A, B
    exponential = expm(augmented * h)
    return float(exponential[0, 0]), exponential[0, 1:].copy()


@pytest.mark.parametrize(("allocator", "tol"), [("pan", 1e-13), ("qp", 1e-8)])
def test_the_closed_form_hold_moves_the_scalar_loop_in_its_last_bits(monkeypatch, allocator,
                                                                     tol):
    """Every recorded signal of the scalar scenario's loop, with the hold in closed form and
    with it by expm: the same to tol of the signal's largest magnitude (the QP baseline's DAQP
    solve amplifies the last bits to about 1e-9)."""
    closed = simulate_loop("scalar", allocator)
    monkeypatch.setattr(scalar_plants, "zoh", _exponential_hold)
    exponential = simulate_loop("scalar", allocator)
    assert closed.dtype.names == exponential.dtype.names
    for name in closed.dtype.names:
        scale = max(1.0, float(np.max(np.abs(exponential[name]))))
        np.testing.assert_allclose(closed[name], exponential[name], rtol=0, atol=tol * scale,
                                   err_msg=name)
