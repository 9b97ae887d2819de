"""The paper's three numerical experiments (scipy DOP853 on the CasADi model), 6 s, no floor."""

import numpy as np
import pytest

from beermat_fmi.model.experiments import orientation_errors, run_experiment


@pytest.fixture(scope="module")
def all_forces():
    return run_experiment("all_forces")


def test_all_forces_converge_to_backspin_and_stay(all_forces):
    t, angle = all_forces.flight.t, np.degrees(all_forces.flight["backspin_angle"])
    at = dict(zip(all_forces.report_times, all_forces.backspin_deg))
    # the paper: a time scale of about half a second; ours: 29° at 0.5 s, 15° at 1 s
    assert 15 < at[0.5] < 45 and at[1.0] < 20 and at[2.0] < 10 and at[6.0] < 2
    late = angle[t >= 1.0]
    assert np.all(np.diff(late) < 1e-6)           # monotone after 1 s: it stays in backspin
    az, el = orientation_errors(all_forces.flight)
    # the paper: phi overshoots its final value, then converges smoothly; theta is monotone
    assert 5 < all_forces.azimuth_overshoot_deg < 30
    # (after a first nutation wobble of 0.004° in the first 20 ms)
    assert np.all(np.diff(np.abs(el[all_forces.flight.t >= 0.05])) <= 1e-9)


@pytest.mark.slow
def test_the_experiment_agrees_with_the_fmu(fmus, all_forces):
    """SciPy DOP853 (the experiment) against the FMU's embedded solver (its own core through the batch
    path), both tight: the backspin angle at every report time to 1e-5 degrees."""
    from beermat_fmi.batch import batch_library
    times = list(all_forces.report_times)
    r = batch_library(fmus[("full", 3)]).fly([{"floor": False, "rtol": 1e-11, "atol": 1e-13}], [0.0, *times],
                                            ["backspin_angle"])
    assert r.errors == [None]
    assert np.degrees(r.values[0, 1:, 0]) == pytest.approx(all_forces.backspin_deg, abs=1e-5)


def test_without_lever_there_is_no_torque_and_no_convergence():
    r = run_experiment("no_lever")
    assert np.allclose(r.flight.axis, [0, 0, 1], atol=1e-9)         # D stays vertical
    assert np.allclose(np.degrees(r.flight["backspin_angle"]), 90, atol=1e-6)


@pytest.mark.slow
def test_without_magnus_and_zero_alpha_drag_it_oscillates_without_converging():
    r = run_experiment("no_magnus_no_drag0")
    t, angle = r.flight.t, np.degrees(r.flight["backspin_angle"])
    late = angle[t >= 3.0]
    assert late.min() > 10                          # never reaches backspin
    ups_downs = np.sum(np.diff(np.sign(np.diff(angle[(t > 0.5) & (t < 4)]))) != 0)
    assert ups_downs >= 4                           # oscillates
    assert r.azimuth_overshoot_deg > 5
