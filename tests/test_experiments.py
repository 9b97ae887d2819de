"""The paper's three numerical experiments (scipy DOP853 on the CasADi model), 6 s, no floor."""

import numpy as np
import pytest

from beermat_fmi.model.experiments import orientation_errors, run_experiment


@pytest.fixture(scope="module")
def all_forces():
    return run_experiment("all_forces")


def test_all_forces_converge_to_backspin_and_stay(all_forces):
    t, angle = all_forces.flight.t, np.degrees(all_forces.flight["backspin_angle"])
    # the paper: it converges to backspin "on a time scale of about half a second": the angle from
    # backspin falls from 90° to 90°/e within 0.5 s ± 20 % (ours: 0.46 s)
    e_folding = t[np.argmax(angle < 90 / np.e)]
    assert 0.4 < e_folding < 0.6
    late = angle[t >= 1.0]
    assert np.all(np.diff(late) < 1e-6) and late[-1] < 2   # monotone after 1 s: it stays in backspin
    az, el = np.degrees(orientation_errors(all_forces.flight))
    # the paper: phi reaches the vicinity of its target "much earlier" than theta (ours: within 10°
    # at 0.21 s against 0.94 s)
    assert 3 * t[np.argmax(np.abs(az) < 10)] < t[np.argmax(np.abs(el) < 10)]
    # the paper: phi overshoots its final value, then converges smoothly; theta is monotone
    assert 5 < all_forces.azimuth_overshoot_deg < 30
    # (after a first nutation wobble of 0.004° in the first 20 ms)
    assert np.all(np.diff(np.abs(el[all_forces.flight.t >= 0.05])) <= 1e-9)


@pytest.mark.slow
def test_the_experiment_agrees_with_the_fmu(fmus, all_forces):
    """SciPy DOP853 (the experiment) against the FMU's embedded solver (one doStep to each report time through
    FMPy), both tight: the backspin angle at every report time to 1e-5 degrees."""
    from beermat_fmi.runtime.simulate import simulate
    times = list(all_forces.report_times)
    r = simulate(fmus[("full", 3)], output_times=[0.0, *times], outputs=["backspin_angle"],
                 values={"floor": False, "rtol": 1e-11, "atol": 1e-13})
    assert np.degrees(r["backspin_angle"][1:]) == pytest.approx(all_forces.backspin_deg, abs=1e-5)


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
