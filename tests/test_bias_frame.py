"""The bias in the earth frame: the heading in the estimator, and its way to the FMUs."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from pan_fmu.adaptation.estimation import EffectivenessRLS, RLSSettings
from pan_fmu.adaptation.stuck import StuckActuatorRLS
from pan_fmu.campaign.config import default_config, load_config, parse_config
from pan_fmu.campaign.report import reproduce_command
from pan_fmu.campaign.runners import make_runner, scenario_of
from pan_fmu.campaign.sampling import draw_case, draw_runs
from pan_fmu.campaign.task import execute
from pan_fmu.cli import main
from pan_fmu.experiment.settings import RunSettings
from pan_fmu.loop import simulate_loop
from pan_fmu.metrics import columns, summarize
from pan_fmu.plants.vessel import B_VESSEL, rotation
from pan_fmu.scenarios import VesselScenario
from pan_fmu.vehicle import VehicleError, parse_vehicle

ROOT = Path(__file__).resolve().parents[1]
BUILD = Path(os.environ.get("PAN_FMU_BUILD", ROOT / "build"))
EARTH = RLSSettings("paper", forgetting=0.99, p0=10.0, p_min=1e-3, p_max=10.0, estimate_bias=True,
                    bias_drift=0.5, bias_frame="earth")


def turning(steps: int = 900, seed: int = 2):
    """A vessel-like regression: thrust with an excitation, a constant current fixed in the
    earth frame; the heading 0, turning to pi over the middle third, then pi. Thruster 6 at
    w = 0.4."""
    rng = np.random.default_rng(seed)
    w = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.4])
    current = np.array([2e-3, -1.5e-3, 5e-4])
    third = steps // 3
    for k in range(steps):
        psi = np.pi * min(max(k - third, 0) / third, 1.0)
        u = 0.1 + 0.1 * rng.standard_normal(6)
        yield u, B_VESSEL @ (w * u) + rotation(psi).T @ current, psi


def test_a_current_fixed_in_the_earth_frame_is_no_error_when_the_vessel_turns():
    """With a slow bias (drift 0.005) the body-frame bias cannot follow the turn and the
    estimates take up the rest; the earth-frame bias has nothing to follow."""
    settings = dataclasses.replace(EARTH, bias_drift=0.005)
    body = EffectivenessRLS(B_VESSEL, dataclasses.replace(settings, bias_frame="body"))
    earth = EffectivenessRLS(B_VESSEL, settings)
    truth = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.4])
    worst = {"body": 0.0, "earth": 0.0}
    for k, (u, y, psi) in enumerate(turning()):
        for frame, rls in (("body", body), ("earth", earth)):
            error = np.abs(rls.update(u, y, psi) - truth).max()
            worst[frame] = max(worst[frame], error) if k >= 300 else 0.0  # from the turn on
    assert worst["earth"] < 0.02 and worst["body"] > 0.04
    assert earth.bias_state == pytest.approx([2e-3, -1.5e-3, 5e-4], rel=1e-3)
    assert earth.bias == pytest.approx(rotation(np.pi).T @ earth.bias_state)


def test_at_heading_zero_the_earth_frame_is_the_body_frame_bit_for_bit():
    body = EffectivenessRLS(B_VESSEL, dataclasses.replace(EARTH, bias_frame="body"))
    earth = EffectivenessRLS(B_VESSEL, EARTH)
    for u, y, _ in turning(150):
        assert earth.update(u, y, 0.0).tolist() == body.update(u, y).tolist()
    assert earth.bias.tolist() == body.bias.tolist()


def test_the_heading_is_required_checked_and_a_non_finite_one_skipped():
    with pytest.raises(ValueError, match="bias_frame must be one of body, earth, got 'ned'"):
        RLSSettings(bias_frame="ned")
    with pytest.raises(ValueError, match="bias_frame 'earth' needs y = .* n = 3"):
        EffectivenessRLS([[1.0, 1.0]], dataclasses.replace(EARTH))
    with pytest.raises(ValueError, match="a bias"):
        EffectivenessRLS(B_VESSEL, dataclasses.replace(EARTH, estimate_bias=False))
    rls = EffectivenessRLS(B_VESSEL, EARTH)
    with pytest.raises(ValueError, match="psi: the heading is needed"):
        rls.update(np.ones(6), np.zeros(3))
    u, y, _ = next(turning())
    w, theta = rls.update(u, y, 0.3), rls.theta.copy()
    assert rls.update(u, y, np.nan).tolist() == w.tolist()
    assert rls.theta.tolist() == theta.tolist()
    stuck = StuckActuatorRLS(B_VESSEL, EARTH)
    assert stuck.update(u, y, np.inf).tolist() == [1.0] * 6


def test_on_the_papers_scenario_the_earth_frame_halves_the_healthy_error():
    base = VesselScenario()
    errors = {}
    for frame in ("body", "earth"):
        scenario = base.replace(rls=dataclasses.replace(base.rls, bias_frame=frame))
        w_hat = columns(simulate_loop(scenario, "pan"), "allocator.w_hat")[-1]
        errors[frame] = np.abs(w_hat[[0, 3, 4, 5]] - 1.0).max()  # thrusters 2 and 3 faulty
        assert w_hat[1] == pytest.approx(0.0, abs=0.05)
        assert w_hat[2] == pytest.approx(0.5, abs=0.05)
    assert errors["earth"] < 0.6 * errors["body"]


def test_a_thruster_stuck_while_saturated_in_the_turn_is_found_at_its_position():
    """A case of examples/campaign_vessel.toml: thruster 5 sticks at 0.0719 at 296.9 s, while
    the vessel turns with thrusters 5 and 6 saturated at 1 (no excitation moves them)."""
    spec = draw_case(load_config(ROOT / "examples" / "campaign_vessel.toml"), 38)[0]
    assert spec.faults[1].token() == "5:stuck:0.0719@296.903"
    scenario = scenario_of(dataclasses.replace(spec, estimator="stuck", bias_frame="earth"))
    assert scenario.rls.bias_frame == "earth"
    result = simulate_loop(scenario, spec.allocator)
    s_hat = columns(result, "allocator.s_hat")[-1]
    assert s_hat[4] == pytest.approx(0.0719, abs=0.05)
    assert summarize(result, scenario)["identified 2 (s)"] <= 100.0


def test_the_bias_frame_reaches_the_fmus_in_cosimulation(tmp_path, capsys):
    for ssp in ("scalar.ssp", "vessel.ssp"):
        if not (BUILD / ssp).is_file():
            pytest.fail(f"{BUILD / ssp} is missing: run `make build` (python build_fmu.py) first")
    argv = ["run", "vessel", "--estimator", "stuck", "--bias-frame", "earth", "--stop-time",
            "30", "--out", str(tmp_path), "--build-dir", str(BUILD)]
    assert main(argv) == 0
    assert "| bias frame | earth |" in (tmp_path / "report.md").read_text()
    result = read_csv(tmp_path / "result.csv")
    settings = RunSettings("vessel", estimator="stuck", bias_frame="earth", stop_time=30.0)
    loop = simulate_loop(settings.model, "pan")
    body = simulate_loop(RunSettings("vessel", estimator="stuck", stop_time=30.0).model, "pan")
    for name in ("allocator.w_hat[1]", "allocator.u[3]", "plant.eta[1]"):
        np.testing.assert_allclose(result[name], loop[name], rtol=0, atol=1e-9, err_msg=name)
    # the heading does reach the allocator: the earth frame is not the body frame here
    assert np.abs(loop["allocator.w_hat[1]"] - body["allocator.w_hat[1]"]).max() > 1e-7
    capsys.readouterr()


def test_the_bias_frame_is_chosen_by_name_where_users_choose_it():
    assert default_config("vessel", runs=1, bias_frame="earth").bias_frame == "earth"
    with pytest.raises(ValueError, match="campaign.bias_frame: 'ned' is not one of body, earth"):
        default_config("vessel", runs=1, bias_frame="ned")
    with pytest.raises(ValueError, match="campaign.bias_frame: 'earth' needs a heading"):
        default_config("scalar", runs=1, bias_frame="earth")
    with pytest.raises(ValueError, match="bias_frame 'earth' needs a heading"):
        RunSettings("scalar", bias_frame="earth")
    settings = RunSettings("vessel", bias_frame="earth")
    assert settings.parameters()["allocator"]["rls_bias_frame"] == "earth"
    assert RunSettings("vessel").parameters()["allocator"]["rls_bias_frame"] == "body"
    row = {"scenario": "vessel", "allocator": "pan", "seed": "1", "faults": "",
           "reference": "", "run_id": "00000-pan"}
    assert "--bias-frame earth" in reproduce_command(row, 557.0, "gauss-seidel", True, None,
                                                     "stuck", "earth")
    assert "--bias-frame" not in reproduce_command(row, 557.0, "gauss-seidel", True, None)
    plane = {"name": "plane", "B": [[1.0, 1.0]], "umin": [-1.0, -1.0], "umax": [1.0, 1.0]}
    assert parse_vehicle(plane).rls.bias_frame == "body"
    with pytest.raises(VehicleError, match="rls.bias_frame: bias_frame 'earth' needs"):
        parse_vehicle({**plane, "rls": {"bias_frame": "earth"}})


def test_the_benchmark_takes_the_bias_frame():
    script = [sys.executable, str(ROOT / "benchmarks" / "stuck_estimator.py")]
    proc = subprocess.run([*script, "--runs", "1", "--estimators", "stuck", "--bias-frame",
                           "earth", "--forgetting", "0.999"], cwd=ROOT, capture_output=True,
                          text=True, check=True)
    assert "in-process loop, RLS bias_frame earth, RLS forgetting 0.999" in proc.stdout
    assert "| stuck | effectiveness (2) |" in proc.stdout
    bad = subprocess.run([*script, "--bias-frame", "ned"], cwd=ROOT, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "--bias-frame" in bad.stderr


def test_a_campaign_run_with_the_earth_frame_reproduces_the_loop_in_cosimulation():
    """[campaign] bias_frame reaches the Allocator FMU (rls_bias_frame) of a co-simulated run."""
    data = {"campaign": {"scenario": "vessel", "runs": 1, "seed": 5, "allocators": ["pan"],
                         "stop_time": 55.7, "estimator": "stuck", "bias_frame": "earth"},
            "faults": {"count": [1, 1], "time": [5.0, 20.0], "kinds": {"stuck": 1}}}
    config = parse_config(data)
    spec = draw_runs(config)[0]
    assert (spec.estimator, spec.bias_frame) == ("stuck", "earth")
    cosim = execute(spec, make_runner(config))
    loop = execute(spec, make_runner(dataclasses.replace(config, runner="loop")))
    body = execute(dataclasses.replace(spec, bias_frame="body"),
                   make_runner(dataclasses.replace(config, runner="loop")))
    assert cosim["status"] == loop["status"] == "ok", cosim["error"]
    names = make_runner(config).metric_names
    for name in names:
        assert cosim[name] == pytest.approx(loop[name], rel=1e-9, abs=1e-12), name
    assert any(body[name] != loop[name] for name in names)
