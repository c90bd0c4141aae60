"""The stuck-actuator estimator: identification in closed loop, the paper's estimator kept."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pan_fmu.adaptation.estimation import EffectivenessRLS, RLSSettings
from pan_fmu.adaptation.stabilised import StabilisedRLS
from pan_fmu.adaptation.stuck import RESPONSE_STEPS, StuckActuatorRLS, make_estimator
from pan_fmu.campaign.config import default_config
from pan_fmu.campaign.report import reproduce_command
from pan_fmu.campaign.runners import fault_schedule
from pan_fmu.campaign.sampling import Fault
from pan_fmu.experiment.settings import RunSettings
from pan_fmu.loop import simulate_loop
from pan_fmu.metrics import columns, estimation_error, fault_truth, summarize
from pan_fmu.plants.faults import FaultEvent, FaultSchedule
from pan_fmu.scenarios import VesselScenario
from pan_fmu.vehicle import rls_settings

#: thruster 4 stuck at -0.2642 of its bound from 106.1 s (a case of examples/campaign_vessel.toml)
STUCK = Fault.from_token("4:stuck:-0.2642@106.132")


def vessel(estimator: str, stop_time: float = 250.0) -> VesselScenario:
    base = VesselScenario()
    return base.replace(faults=fault_schedule([STUCK], 6), seed=865382, stop_time=stop_time,
                        rls=dataclasses.replace(base.rls, estimator=estimator))


def test_a_stuck_thruster_is_identified_in_closed_loop_effectiveness_and_position():
    scenario = vessel("stuck")
    result = simulate_loop(scenario, "pan")
    w_hat, s_hat = columns(result, "allocator.w_hat"), columns(result, "allocator.s_hat")
    assert w_hat[-1, 3] <= 0.1  # thruster 4 does not respond to its command
    assert s_hat[-1, 3] == pytest.approx(STUCK.value, abs=0.1)  # and sits at its position
    assert np.all(np.delete(s_hat[-1], 3) == 0.0)  # no other thruster is taken as stuck
    assert np.all(np.delete(w_hat[-1], 3) > 0.9)
    assert np.all(s_hat[result["time"] < STUCK.time] == 0.0)
    summary = summarize(result, scenario)
    assert summary["identified 1 (s)"] <= 100.0
    # the paper's estimator finds w_hat_4 -> 0 too, but has no position: never identified
    paper = summarize(simulate_loop(vessel("paper"), "pan"), vessel("paper"))
    assert paper["identified 1 (s)"] == np.inf


def test_the_allocator_allocates_what_the_stuck_thruster_does_not_produce():
    scenario = vessel("stuck")
    s_hat = columns(simulate_loop(scenario, "pan"), "allocator.s_hat")[-1]
    assert s_hat[3] != 0.0
    # a block that holds the estimates (thruster 4 stuck at s_hat[3], the others healthy)
    allocator = scenario.replace(adaptive=False).make_allocator("pan")
    allocator.estimator.rls.theta[:6] = [1.0, 1.0, 1.0, 0.0, 1.0, 1.0]
    allocator.estimator._positions[:] = s_hat
    v = np.array([0.004, -0.003, 0.001])
    out = allocator.step(0.0, scenario.step, v, np.zeros(3))
    assert out.s_hat.tolist() == s_hat.tolist()
    # B diag(w_hat) u + B s_hat = v: the others produce what thruster 4 does not
    achieved = scenario.B_matrix @ (out.w_hat * out.u + s_hat)
    assert achieved == pytest.approx(v, rel=1e-9, abs=1e-12)
    # the paper's allocator, the same w_hat and no position, counts on nothing stuck
    paper = vessel("paper").replace(adaptive=False).make_allocator("pan")
    paper.estimator.theta[:6] = [1.0, 1.0, 1.0, 0.0, 1.0, 1.0]
    u = paper.step(0.0, scenario.step, v, np.zeros(3)).u
    assert scenario.B_matrix @ (out.w_hat * u) == pytest.approx(v, rel=1e-9, abs=1e-12)


def test_the_papers_estimator_is_unchanged_when_selected_bit_for_bit():
    """The paper's scenario: w_hat of the loop is exactly a bare EffectivenessRLS fed the
    loop's (u, y) pairs, and no actuator is ever taken as stuck."""
    scenario = VesselScenario().replace(stop_time=120.0)
    assert scenario.rls.estimator == "paper"
    result = simulate_loop(scenario, "pan")
    u, y = columns(result, "allocator.u"), columns(result, "observer.y")
    w_hat = columns(result, "allocator.w_hat")
    rls = EffectivenessRLS(scenario.B_matrix, scenario.rls)
    replay = np.array([rls.update(u[k], y[k + 1]) for k in range(len(result) - 1)])
    assert np.array_equal(replay, w_hat[1:])
    assert not columns(result, "allocator.s_hat").any()


def test_a_toy_plant_with_a_stuck_actuator():
    rls = StuckActuatorRLS([[1.0, 1.0, 1.0]], RLSSettings("stuck", forgetting=0.98, bias_drift=1.0),
                           bounds=(-5.0, 5.0), lookback=5)
    rng = np.random.default_rng(3)
    for k in range(300):
        u = 1.0 + 0.3 * rng.standard_normal(3)
        applied = np.where(np.arange(3) == 1, 1.5, u) if k >= 50 else u
        rls.update(u, [applied.sum()])
    assert rls.stuck.tolist() == [False, True, False]
    assert rls.w[1] <= 0.1 and rls.positions[1] == pytest.approx(1.5, abs=0.1)
    assert rls.positions[[0, 2]].tolist() == [0.0, 0.0]
    w, positions = rls.w, rls.positions
    assert rls.update([np.nan, 1.0, 1.0], [3.0]).tolist() == w.tolist()  # skipped
    assert rls.positions.tolist() == positions.tolist()


def test_the_estimator_is_chosen_and_validated_by_name():
    assert type(make_estimator([[1.0, 1.0]])) is StabilisedRLS
    assert type(make_estimator([[1.0, 1.0]], RLSSettings(estimator="paper"))) is EffectivenessRLS
    assert type(make_estimator([[1.0, 1.0]], RLSSettings(estimator="stuck"))) is StuckActuatorRLS
    with pytest.raises(ValueError, match="estimator must be one of stabilised, paper, stuck, got "
                                         "'kalman'"):
        RLSSettings(estimator="kalman")
    with pytest.raises(ValueError, match="rls_estimator must be one of stabilised, paper, stuck"):
        rls_settings({"estimator": "kalman"}, "rls_")
    with pytest.raises(ValueError, match="rls_estimator must be a string, got 3"):
        rls_settings({"estimator": 3}, "rls_")
    with pytest.raises(ValueError,
                       match="campaign.estimator: 'kalman' is not one of stabilised, paper"):
        default_config("vessel", runs=1, estimator="kalman")
    with pytest.raises(ValueError, match="estimator"):
        RunSettings("vessel", estimator="kalman")
    with pytest.raises(ValueError, match="w_low, w_measure, w_high"):
        StuckActuatorRLS([[1.0, 1.0]], w_low=0.5, w_high=0.4)
    with pytest.raises(ValueError, match="lookback"):
        StuckActuatorRLS([[1.0, 1.0]], lookback=0)


def test_the_estimator_reaches_the_runs_and_their_reproducing_commands():
    config = default_config("vessel", runs=1, estimator="stuck")
    assert config.estimator == "stuck"
    settings = RunSettings("vessel", estimator="stuck")
    assert settings.model.rls.estimator == "stuck"
    assert settings.parameters()["allocator"]["rls_estimator"] == "stuck"
    assert RunSettings("vessel").parameters()["allocator"]["rls_estimator"] == "paper"
    row = {"scenario": "vessel", "allocator": "pan", "seed": "1", "faults": STUCK.token(),
           "reference": "", "run_id": "00000-pan"}
    assert "--estimator stuck" in reproduce_command(row, 557.0, "gauss-seidel", True, None,
                                                    "stuck")
    assert "--estimator" not in reproduce_command(row, 557.0, "gauss-seidel", True, None)


def test_a_stuck_actuator_counts_as_w_zero_at_its_position():
    faults = FaultSchedule.from_events(2, [FaultEvent(1.0, 1, 1.0, stuck_at=0.3)])
    w, s = fault_truth(faults, np.array([0.0, 2.0]))
    assert w.tolist() == [[1.0, 1.0], [1.0, 0.0]] and s.tolist() == [[0.0, 0.0], [0.0, 0.3]]
    names = ["time", "allocator.w_hat[1]", "allocator.w_hat[2]", "plant.w[1]", "plant.w[2]"]
    result = np.zeros(2, dtype=[(n, float) for n in names])
    result["time"] = [0.0, 2.0]
    result["allocator.w_hat[1]"], result["plant.w[1]"], result["plant.w[2]"] = 1.0, 1.0, 1.0
    result["allocator.w_hat[2]"] = [1.0, 0.0]
    assert estimation_error(result).tolist() == [0.0, 1.0]  # against the plant's w
    assert estimation_error(result, faults).tolist() == [0.0, 0.0]  # no position to compare
    with_position = np.zeros(2, dtype=result.dtype.descr + [("allocator.s_hat[1]", float),
                                                            ("allocator.s_hat[2]", float)])
    for name in names:
        with_position[name] = result[name]
    assert estimation_error(with_position, faults, 0.5).tolist() == [0.0, pytest.approx(0.6)]
    with_position["allocator.s_hat[2]"] = [0.0, 0.3]
    assert estimation_error(with_position, faults).tolist() == [0.0, 0.0]


def test_the_benchmark_prints_the_tables_per_estimator():
    root = Path(__file__).resolve().parents[1]
    script = [sys.executable, str(root / "benchmarks" / "stuck_estimator.py")]
    proc = subprocess.run([*script, "--runs", "1"], cwd=root, capture_output=True, text=True,
                          check=True)
    assert "2 runs with faults (1 cases x pan, qp)" in proc.stdout
    assert "| paper | effectiveness (2) |" in proc.stdout
    assert "| stuck | effectiveness (2) |" in proc.stdout
    bad = subprocess.run([*script, "--estimators", "kalman"], cwd=root, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "--estimators must name stabilised, paper, stuck" in bad.stderr


#: a plant of four thrusters with distinct columns, the RLS tuned as the vessel's (covariance
#: bounded by 10, a drifting bias), the commands a slow demand plus an excitation of 0.1
TOY_B = np.array([[1.0, 0.0, 0.7, -0.7], [0.0, 1.0, 0.7, 0.7], [0.3, -0.3, 0.2, -0.2]])
TOY_RLS = RLSSettings("stuck", forgetting=0.99, p0=10.0, p_min=1e-3, p_max=10.0, jump_threshold=0.3,
                      estimate_bias=True, bias_drift=0.5)


def toy_run(seed: int, applied_of, steps: int = 600, test: bool = True):
    """Run a StuckActuatorRLS on the toy plant: y = B applied_of(k, u) + a constant force +
    noise of 0.01; return the estimator and the update (or None) at which thruster 3 was
    first taken as stuck, checking on every update that no other thruster is, and that the
    response test finds no healthy thruster not responding."""
    rls = StuckActuatorRLS(TOY_B, TOY_RLS, bounds=(-1.0, 1.0))
    if not test:  # the earlier rules alone: the fast RLS's estimate and w_hat itself
        rls.not_responding = lambda: np.zeros(4, dtype=bool)
    rng = np.random.default_rng(seed)
    found = None
    for k in range(steps):
        u = np.clip(0.3 * np.sin(2 * np.pi * k / 300 + np.arange(4))
                    + 0.1 * rng.standard_normal(4), -1.0, 1.0)
        y = TOY_B @ applied_of(k, u) + [0.05, -0.025, 0.01] + 0.01 * rng.standard_normal(3)
        rls.update(u, y)
        if found is None and rls.stuck[2]:
            found = k
        assert not rls.stuck[[0, 1, 3]].any()
        if test:
            assert not rls.not_responding()[[0, 1, 3]].any()
    return rls, found


def test_the_response_test_finds_a_stuck_thruster_within_its_window_and_no_healthy_one():
    def stuck(k, u):
        return np.where((np.arange(4) == 2) & (k >= 200), 0.3, u)

    for seed in range(3):
        rls, found = toy_run(seed, stuck)
        # found once the window holds only updates after the stick, before the earlier rules
        assert 200 <= found < 200 + RESPONSE_STEPS
        assert toy_run(seed, stuck, test=False)[1] > found
        assert rls.w[2] <= 0.1 and rls.positions[2] == pytest.approx(0.3, abs=0.02)
        gain, error, freedom = rls.response()
        assert abs(gain[2]) < 0.1 and np.all(np.abs(np.delete(gain, 2) - 1.0) < 0.1)
        assert np.all(freedom > 0.0) and np.all(error < 0.1)


def test_the_response_test_takes_neither_a_healthy_nor_a_lost_thruster_as_not_responding():
    def lost(k, u):  # thruster 3 keeps half its effectiveness from update 200 on
        return np.where((np.arange(4) == 2) & (k >= 200), 0.5 * u, u)

    for seed in range(3):
        rls, found = toy_run(seed, lost, steps=1000)
        assert found is None and not rls.not_responding().any()
        assert rls.response()[0][2] == pytest.approx(0.5, abs=0.1)
    fresh = StuckActuatorRLS(TOY_B, TOY_RLS)  # no window yet: no decision, no gain
    assert not fresh.not_responding().any() and np.isnan(fresh.response()[0]).all()
