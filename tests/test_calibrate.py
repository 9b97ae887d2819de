"""Calibrating the full model to per-flight tables: the tables, the forward chain against SciPy, recovery."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from beermat_fmi import calibrate as cal
from beermat_fmi.flightdata import FlightData
from beermat_fmi.identify import fit_flight
from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.model.scipy_flight import fly_scipy

from test_cli import run

DATA = Path(cal.__file__).parent / "data"
#: a model whose flights of these sets all have the closed form's shape (the paper's c_magnus = 3 does not)
TRUTH = FullParameters().replace(c_magnus=0.3)
TREADMILLS = [(5000, 0), (10000, 0), (10000, 5000), (10500, 5000), (13000, 5000), (15000, -3000), (15000, 0)]


def test_paper_rows_are_the_two_tables_joined():
    with open(DATA / "paper_fit_results.csv") as f:
        fits = list(csv.DictReader(f))
    with open(DATA / "paper_flight_sets.csv") as f:
        sets = {r["set"]: r for r in csv.DictReader(f)}
    rows = cal.paper_rows()
    assert [r.fit for r in rows] == [f["fit"] for f in fits] and len(rows) == 13
    for row, f in zip(rows, fits):
        s = sets[f["set"]]
        assert (row.u_l, row.u_r) == (float(s["u_l_rpm"]), float(s["u_r_rpm"]))
        assert (row.lam, row.lam_err, row.t_i, row.t_i_err) == tuple(
            float(f[k]) for k in ("lambda_per_s", "lambda_err_per_s", "t_i_s", "t_i_err_s"))


def test_a_written_table_reads_back(tmp_path):
    path = cal.write_table(cal.paper_rows(), tmp_path / "t.csv")
    assert cal.read_table(path) == cal.paper_rows()


@pytest.mark.parametrize("edit, message", [
    (lambda rows: [{k: v for k, v in r.items() if k != "u_r_rpm"} for r in rows], "missing column(s) u_r_rpm"),
    (lambda rows: [{**rows[0], "lambda_per_s": "fast"}] + rows[1:], "line 2: lambda_per_s must be a number"),
    (lambda rows: rows[:2] + [{**rows[2], "t_i_err_s": "-0.001"}] + rows[3:], "line 4: t_i_err_s must be > 0"),
    (lambda rows: [{**rows[0], "lambda_err_per_s": "nan"}] + rows[1:], "lambda_err_per_s must be finite"),
    (lambda rows: [{**rows[0], "u_r_rpm": rows[0]["u_l_rpm"]}] + rows[1:], "throws without spin"),
    (lambda rows: rows[:2], "2 row(s); the calibration needs at least 3"),
])
def test_a_bad_table_is_named(tmp_path, edit, message):
    rows = [dict(zip(cal.TABLE_COLUMNS, map(str, (r.fit, r.set, r.lam, r.lam_err, r.t_i, r.t_i_err, r.u_l, r.u_r))))
            for r in cal.paper_rows()]
    rows = edit(rows)
    path = tmp_path / "bad.csv"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(cal.CalibrationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        cal.read_table(path)


def test_bad_requests_are_named():
    with pytest.raises(cal.CalibrationError, match="distinct names"):
        cal.calibrate(names=("c_bogus",))
    with pytest.raises(cal.CalibrationError, match="give fewer coefficients"):
        cal.calibrate(cal.paper_rows()[:3], names=("c_magnus", "c_lever", "c_dyn"))
    for bad in (dict(height=0.0), dict(theta0=2.0), dict(fps=5.0), dict(window=-1.0)):
        with pytest.raises(cal.CalibrationError):
            cal.Launch(**bad)


@pytest.mark.slow
def test_forward_chain_against_scipy():
    """The simulated lambda, t_i of a set equal those of an independent SciPy (DOP853) flight of the same throw."""
    from beermat_fmi.throws import rpm_to_throw
    for u_l, u_r in ((5000, 0), (15000, 0)):
        ours = cal.simulated_fit(TRUTH, u_l, u_r)
        v0, omega0 = rpm_to_throw(u_l, u_r)
        t_eval = np.arange(5001) / 500
        f = fly_scipy(TRUTH, 10.0, InitialConditions(z0=0.98, vx0=v0, vz0=0.0, dpsi0=omega0), floor=True,
                      t_eval=t_eval)
        frames = f.t <= math.floor(f.landing_time * 500) / 500 + 1e-12
        ref = fit_flight(FlightData(f.t[frames], None, f["y"][frames], None), eps_interval=False)
        assert ours.lam == pytest.approx(ref.lam, rel=1e-6) and ours.t_i == pytest.approx(ref.t_i, rel=1e-6)
        assert 0.5 < ours.lam < 5 and 0.02 < ours.t_i < 0.3           # a closed-form-shaped flight


@pytest.mark.slow
def test_synthetic_tables_calibrate_back_to_their_coefficients():
    """Tables from the full model with known coefficients: exact without noise; with noise at 1 % (lambda)
    and 2 % (t_i), within the reported errors over several draws, chi2/dof near 1."""
    base = FullParameters().replace(c_magnus=1.0, c_lever=0.3)           # the start, away from the truth
    names = ("c_magnus", "c_lever")
    truth = np.array([TRUTH.flat()[n] for n in names])
    exact = cal.calibrate(cal.synthetic_rows(TRUTH, TREADMILLS), names, base=base, grid_points=1, unweighted=False)
    assert np.array(list(exact.weighted.values.values())) == pytest.approx(truth, rel=1e-6)
    pulls, chi2 = [], []
    for seed in (1, 2, 3):
        c = cal.calibrate(cal.synthetic_rows(TRUTH, TREADMILLS, seed=seed), names, base=base, grid_points=1,
                          unweighted=False)
        values = np.array(list(c.weighted.values.values()))
        errors = np.array(list(c.weighted.errors.values()))
        assert np.all(errors > 0) and np.all(errors < 0.1 * truth)        # determined, and not absurdly well
        pulls.append((values - truth) / errors)
        chi2.append(c.weighted.chi2_dof)
    pulls = np.array(pulls)
    assert np.all(np.abs(pulls) < 3.5), pulls
    assert 0.2 < np.mean(chi2) < 3, chi2
    assert exact.verdict() == []                                           # a model that fits says nothing


@pytest.mark.slow
def test_calibrate_command_on_a_users_table(tmp_path):
    truth = FullParameters().replace(c_lever=0.45)          # the command starts from the defaults (0.393)
    rows = cal.synthetic_rows(truth, [(5000, 0), (10000, 5000), (10500, 5000), (11000, 5000)], seed=4)
    cal.write_table(rows, tmp_path / "mine.csv")
    proc = run("calibrate", "--table", "mine.csv", "--coefficients", "c_lever", "--grid", "1", "--json",
               "--plot", "cal.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.splitlines()[-1])
    for key in ("lambda0", "lambda0_err", "lambda1", "lambda1_err", "chi2_dof", "coefficients", "coefficients_err",
                "sets", "unweighted", "verdict"):
        assert key in out
    assert out["coefficients"]["c_lever"] == pytest.approx(0.45,
                                                           abs=4 * out["coefficients_err"]["c_lever"])
    assert [s["fit"] for s in out["sets"]] == ["1", "2", "3", "4"]
    assert out["sets"][0]["lambda"] == pytest.approx(rows[0].lam)
    assert all(s["lambda_calibrated"] == pytest.approx(s["lambda"], abs=4 * s["lambda_err"]) for s in out["sets"])
    assert (tmp_path / "cal.png").stat().st_size > 20_000
    text = run("calibrate", "--table", "mine.csv", "--coefficients", "c_lever", "--grid", "1", cwd=tmp_path)
    assert text.returncode == 0 and "lambda fit, measured (the table):" in text.stdout and "c_lever = " in text.stdout


@pytest.mark.parametrize("args, message", [
    (("--coefficients", "c_bogus"), "coefficients must be distinct names"),
    (("--table", "none.csv"), "no table file none.csv"),
    (("--fps", "0"), "fps must be >= 20"),
    (("--tilt", "100"), "launch tilt must be within"),
])
def test_calibrate_command_refuses_bad_input(tmp_path, args, message):
    proc = run("calibrate", *args, cwd=tmp_path)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1


@pytest.mark.slow
def test_the_shipped_preset_is_the_calibrations_optimum():
    """beer_mat_calibrated's coefficients sit at the weighted calibration's optimum on the paper's table (a
    Gauss-Newton step from them is below a tenth of their errors; c_magnus on its bound 0, pushed below it),
    and their errors and correlation are the Jacobian's."""
    from beermat_fmi.model import preset
    p = preset("beer_mat_calibrated")
    rows, names = cal.paper_rows(), list(p.coefficients)
    base = FullParameters().replace(**p.coefficients)

    def residuals(values):
        return cal._residuals(cal.simulate_table(base.replace(**dict(zip(names, values))), rows), rows, True)
    q = np.array([p.coefficients[n] for n in names])
    r = residuals(q)
    J = np.empty((r.size, q.size))
    for k in range(q.size):
        h = 1e-4 * max(abs(q[k]), 1e-2)
        up = q.copy()
        up[k] += h
        if q[k] == 0:                                         # one-sided on the bound
            J[:, k] = (residuals(up) - r) / h
        else:
            down = q.copy()
            down[k] -= h
            J[:, k] = (residuals(up) - residuals(down)) / (2 * h)
    assert q[names.index("c_magnus")] == 0 and (J[:, names.index("c_magnus")] @ r) > 0   # chi2 rises from 0
    free = [k for k, n in enumerate(names) if n != "c_magnus"]
    Jf = J[:, free]
    step = -np.linalg.lstsq(Jf, r, rcond=None)[0]
    chi2_dof = r @ r / (r.size - len(free))
    cov = np.linalg.inv(Jf.T @ Jf) * chi2_dof
    err = np.sqrt(np.diag(cov))
    shipped = np.array([p.coefficient_errors[names[k]] for k in free])
    assert np.all(np.abs(step) < 0.1 * err), (step, err)
    assert err == pytest.approx(shipped, rel=0.1)
    assert cov[0, 1] / (err[0] * err[1]) == pytest.approx(p.coefficient_correlation[free[0]][free[1]], abs=0.05)
    import re
    stated = float(re.search(r"chi2/dof = ([0-9.e+]+)", p.source).group(1))
    assert chi2_dof == pytest.approx(stated, rel=0.1)


@pytest.mark.slow
def test_predict_full_flies_the_calibrated_model(tmp_path):
    from beermat_fmi.model import Disk
    from beermat_fmi.throws import rpm_to_throw
    shipped = cal.CalibratedCoefficients.shipped()
    v0, omega0 = rpm_to_throw(5000, 0)
    out = cal.predict_full(Disk(), v0, omega0, 0.98, shipped)
    direct = cal.simulated_fit(FullParameters().replace(**shipped.values), 5000, 0)     # the same throw
    assert out["tau"] == pytest.approx(direct.tau, rel=1e-9) and out["t_i"] == pytest.approx(direct.t_i, rel=1e-9)
    # the error: the tau of c_lever moved by its error, against linear propagation of that one coefficient
    one = cal.CalibratedCoefficients(shipped.values, {n: (e if n == "c_lever" else 0.0)
                                                      for n, e in shipped.errors.items()},
                                     shipped.correlation, "c_lever only")
    moved = cal.simulated_fit(FullParameters().replace(**{**shipped.values,
                                                          "c_lever": shipped.values["c_lever"]
                                                          + shipped.errors["c_lever"]}), 5000, 0)
    assert cal.predict_full(Disk(), v0, omega0, 0.98, one)["tau_err"] == pytest.approx(
        abs(moved.tau - direct.tau), rel=0.1)
    proc = run("predict", "--model", "full", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["tau"] == pytest.approx(out["tau"], rel=1e-9) and got["effective"]["tau"] > 0
    assert got["coefficients"] == shipped.values
    bad = run("predict", "--model", "full", "--all", cwd=tmp_path)
    assert bad.returncode == 2 and "one throw" in bad.stderr
    (tmp_path / "c.json").write_text('{"coefficients": {"c_lever": -1}, "coefficients_err": {"c_lever": 0.1}, '
                                     '"correlation": [[1]]}')
    bad = run("predict", "--model", "full", "--calibration", "c.json", cwd=tmp_path)
    assert bad.returncode == 2 and "the value of c_lever must be a number >= 0" in bad.stderr


@pytest.mark.slow
def test_simulate_with_the_calibrated_preset_sets_its_coefficients(build_dir):
    from beermat_fmi.model import preset
    from beermat_fmi.simulate import simulate
    r = simulate("full", preset="beer_mat_calibrated")
    for name, value in preset("beer_mat_calibrated").coefficients.items():
        assert r.start_values[name] == value
    plain = simulate("full", preset="beer_mat")
    assert "c_lever" not in plain.start_values and r.landing_time != pytest.approx(plain.landing_time, abs=1e-3)


def test_profile_interval_of_a_determined_coefficient_is_its_error():
    """On a nearly linear problem (one coefficient) the profile-likelihood interval is the Gauss-Newton
    value +- error; flown on a process pool, the tables equal the serial ones."""
    from concurrent.futures import ProcessPoolExecutor
    truth = FullParameters().replace(c_lever=0.45)
    rows = cal.synthetic_rows(truth, [(5000, 0), (10000, 5000), (10500, 5000), (11000, 5000)], seed=4)
    c = cal.calibrate(rows, ("c_lever",), grid_points=1, unweighted=False, profile="all", workers=1)
    value, err = c.weighted.values["c_lever"], c.weighted.errors["c_lever"]
    lo, hi = c.weighted.intervals["c_lever"]
    assert lo == pytest.approx(value - err, abs=0.15 * err) and hi == pytest.approx(value + err, abs=0.15 * err)
    assert c.as_dict()["coefficients_interval"] == {"c_lever": [lo, hi]}
    with ProcessPoolExecutor(2, mp_context=cal._process_context()) as pool:
        pooled = cal.simulate_table(truth, rows, pool=pool)
    assert np.array_equal(pooled, cal.simulate_table(truth, rows))
