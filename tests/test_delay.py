"""The measurement delay found from the data: in the library, and in the scenario archives."""

from __future__ import annotations

import numpy as np
import pytest

from pan_fmu.adaptation.adaptive import AdaptiveAllocator, check_delay
from pan_fmu.adaptation.delay import DelayDetector
from pan_fmu.adaptation.estimation import RLSSettings
from pan_fmu.experiment.identification import Trial, run_trial
from pan_fmu.vehicle import parse_vehicle

PAIR = parse_vehicle({"name": "Pair", "B": [[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]], "umin": -1.0,
                      "umax": 1.0, "experiment": {"stop_time": 10.0, "step": 0.02}})


@pytest.mark.parametrize("delay", [1, 2, 3, 5, 8])
def test_the_delay_is_found_within_a_few_calls_and_kept(delay):
    result = run_trial(PAIR, Trial(delay=delay, faults=((6.0, 1, 0.5),), stop_time=10.0))
    found = np.flatnonzero(result.delay == delay)
    assert found.size and found[0] <= delay + 3  # the calls before the first changes of y
    assert np.all(result.delay[found[0]:] == delay)
    assert result.drift < 1e-9 and result.identification[0] < 1.0


def test_a_delay_that_changes_is_followed_within_two_memories():
    """The scores forget over 2 s: a delay that changes at 2 s is followed by 6 s."""
    detector = DelayDetector(PAIR.B, PAIR.umin, PAIR.umax)
    rng = np.random.default_rng(0)
    commands = [rng.uniform(-1, 1, 3) for _ in range(1000)]
    seen = []
    for k in range(10):
        detector.record(commands[k])
    for k in range(10, 1000):
        delay = 2 if k < 200 else 4
        seen.append(detector.observe(PAIR.B @ commands[k - delay], 0.01))
        detector.record(commands[k])
    assert seen[5:190] == [2] * 185 and seen[590:] == [4] * 400


def test_standing_commands_leave_the_delay_as_it_is():
    """While the commands stand still every candidate explains y: no reason to move."""
    detector = DelayDetector(PAIR.B, PAIR.umin, PAIR.umax, delay=3)
    command = np.array([0.2, -0.4, 0.6])
    for k in range(200):
        noise = 1e-3 * np.sin(k)
        assert detector.observe(PAIR.B @ command + noise, 0.01) == 3
        detector.record(command)
    assert not detector.confirmed


def test_a_silent_or_broken_y_is_not_scored():
    detector = DelayDetector(PAIR.B, PAIR.umin, PAIR.umax)
    for k in range(9):
        detector.record(np.full(3, 0.1 * k))
    detector.observe([0.1, 0.2], 0.01)
    before = detector.energy
    detector.observe([np.nan, 0.2], 0.01)
    assert not detector.scored
    detector.observe([0.1, 0.3], 0.01)  # no change across the gap
    assert not detector.scored and detector.energy == before
    detector.observe([0.1, 0.4], 0.01)
    assert detector.scored and detector.energy > before


def test_an_offset_the_model_does_not_hold_does_not_move_the_delay():
    """A current or a stuck actuator adds a slow force to y: the changes of y ignore it."""
    rng = np.random.default_rng(3)
    commands = [rng.uniform(-1, 1, 3) for _ in range(300)]
    detector = DelayDetector(PAIR.B, PAIR.umin, PAIR.umax)
    for k in range(300):
        offset = np.array([0.8, -0.5]) + 0.001 * k
        delay = detector.observe(PAIR.B @ commands[k - 3] + offset if k >= 3 else offset, 0.01)
        detector.record(commands[k])
    assert delay == 3


def test_the_allocator_reports_the_delay_and_an_explicit_one_is_kept():
    auto = AdaptiveAllocator(PAIR.B, -1.0, 1.0)
    fixed = AdaptiveAllocator(PAIR.B, -1.0, 1.0, measurement_delay=2)
    assert auto.outputs.delay == 1 and fixed.outputs.delay == 2
    assert auto.detector is not None and fixed.detector is None
    assert AdaptiveAllocator(PAIR.B, -1.0, 1.0, adaptive=False).detector is None
    for bad in (0, 101, 1.5, "soon", True):
        with pytest.raises(ValueError, match="measurement_delay"):
            check_delay(bad)


def test_with_the_papers_rls_the_delay_is_found_too():
    result = run_trial(PAIR, Trial(delay=3, faults=(), stop_time=4.0), rls=RLSSettings("paper"))
    assert result.delay[-1] == 3
