"""The estimate of w on example vehicles with the defaults: what benchmarks/estimation.py shows.

Every vehicle runs with ``RLSSettings()`` (the paper's files select the paper's RLS for their
scenarios; here they run with the default) and the measurement delay found by the allocator.
Goals: no drift with exact y (<= 1e-9), a loss to 0.5 and a total loss identified within 0.05
in <= 2 s in open loop and <= 5 s in a closed loop, within 0.1 in <= 10 s with 1 % noise.
"""

from __future__ import annotations

import numpy as np
import pytest

from pan_fmu.adaptation.estimation import RLSSettings
from pan_fmu.build import VEHICLES_DIR
from pan_fmu.experiment.identification import Trial, run_trial, stacked_rank
from pan_fmu.vehicle import load_vehicle

#: vehicles that the commands identify, and those that need the excitation (twins, HARV)
IDENTIFIED = ["octocopter", "hexacopter", "admire"]
EXCITED = ["harv", "paper_scalar", "paper_vessel"]


def vehicle_of(stem: str):
    return load_vehicle(VEHICLES_DIR / f"{stem}.toml")


@pytest.mark.parametrize("stem", IDENTIFIED + EXCITED)
def test_the_commands_or_the_excitation_identify_w(stem):
    vehicle = vehicle_of(stem)
    alone, excited = stacked_rank(vehicle, excitation=0.0), stacked_rank(vehicle)
    assert excited == vehicle.m
    assert (alone == vehicle.m) == (stem in IDENTIFIED)


@pytest.mark.parametrize("stem", IDENTIFIED + EXCITED)
@pytest.mark.parametrize("loop,goal", [("open", 2.0), ("closed", 5.0)])
def test_exact_data_no_drift_and_faults_identified_in_time(stem, loop, goal):
    result = run_trial(vehicle_of(stem), Trial(loop=loop), rls=RLSSettings())
    assert result.drift <= 1e-9
    assert max(result.identification) <= goal, result.identification
    assert np.all(result.delay == 1)


@pytest.mark.slow
@pytest.mark.parametrize("stem", ["octocopter", "harv", "paper_vessel"])
def test_noisy_data_faults_identified_within_a_tenth_in_ten_seconds(stem):
    result = run_trial(vehicle_of(stem), Trial(noise=0.01, loop="closed"), rls=RLSSettings())
    assert max(result.identification) <= 10.0, result.identification


@pytest.mark.parametrize("stem", ["hexacopter", "paper_scalar"])
def test_the_delay_of_a_loop_of_three_is_found(stem):
    """plant -> controller -> allocator under Jacobi: y two calls after its command."""
    result = run_trial(vehicle_of(stem), Trial(loop="closed", delay=2), rls=RLSSettings())
    assert result.delay[-1] == 2 and result.drift <= 1e-9
    assert max(result.identification) <= 5.0


def test_the_papers_rls_at_its_defaults_fails_where_the_default_does_not():
    """The comparison of the benchmark's second table: the paper's RLS, at its defaults, on
    the octocopter with exact data leaves w = 1 (the rounding it amplifies)."""
    result = run_trial(vehicle_of("octocopter"), Trial(faults=(), stop_time=6.0),
                       rls=RLSSettings("paper"), measurement_delay=1)
    assert result.drift > 0.1
