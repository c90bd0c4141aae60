"""The named variants: what the estimator's accuracy and the paper's claims depend on."""

from __future__ import annotations

import numpy as np
import pytest

from pan_fmu.metrics import columns
from pan_fmu.variants import VARIANTS, main, simulate_variant, variant_metrics


def _final_errors(result):
    w_hat, w = columns(result, "allocator.w_hat")[-1], columns(result, "plant.w")[-1]
    error, healthy = np.abs(w_hat - w), w == 1.0
    return error[healthy].max(), error[~healthy].max()


def test_the_paper_vessel_healthy_thrusters_end_low_and_a_faster_bias_fixes_it():
    """Defaults: healthy estimates 3-6 % low; bias_drift 2: healthy within 0.02 of 1, the lost
    and the halved thruster within 0.05 of their truth (docs/reproducing.md)."""
    _, paper, _ = simulate_variant("paper-vessel")
    _, tracked, _ = simulate_variant("vessel-bias-tracking")
    healthy, faulty = _final_errors(paper)
    assert 0.05 < healthy < 0.06 and faulty < 0.05
    healthy, faulty = _final_errors(tracked)
    assert healthy < 0.02 and faulty < 0.05


@pytest.mark.parametrize("allocator", ["pan", "qp"])
def test_the_earth_frame_bias_meets_both_goals_on_the_paper_vessel(allocator):
    """bias_frame earth, bias_drift 1: healthy within 0.02 of 1, faulty within 0.05."""
    _, earth, _ = simulate_variant("vessel-earth-bias", allocator)
    healthy, faulty = _final_errors(earth)
    assert healthy < 0.02 and faulty < 0.05


def test_weighted_qp_is_worse_than_pan_in_y_and_psi_in_the_first_50_s():
    """Figure 13's claim holds with (44) weighted 1:1; with the default weights it is reversed."""
    def early(name, allocator):
        values = variant_metrics(*simulate_variant(name, allocator))
        return values["iae0-50 plant.eta[2]"], values["iae0-50 plant.eta[3]"]

    pan = early("paper-vessel", "pan")
    assert all(q < p for q, p in zip(early("paper-vessel", "qp"), pan, strict=True))
    assert all(q > p for q, p in zip(early("vessel-qp-weighted", "qp"), pan, strict=True))


def test_only_qp_takes_the_weights_and_a_bad_name_is_named():
    assert VARIANTS["scalar-qp-weighted"].allocator_options("direct") == {}
    with pytest.raises(ValueError, match="variant must be one of"):
        simulate_variant("vessel-stuck")


def test_the_command_prints_the_metrics(capsys):
    assert main(["paper-vessel", "--allocators", "pan"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# paper-vessel") and "deviation peak 1 0.0447" in out
