"""Calibrating the full model to per-flight tables: the tables, the forward chain against SciPy, recovery."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

import beermat_fmi
from beermat_fmi.fits import calibrate as cal
from beermat_fmi.fits import calibration_flights as flights
from beermat_fmi.fits import calibration_outer as outer
from beermat_fmi.fits import flight_tables as tables
from beermat_fmi.fits import full_predict as fp
from beermat_fmi.fits.flightdata import FlightData
from beermat_fmi.fits.identify import fit_flight
from beermat_fmi.model import FullParameters, InitialConditions
from beermat_fmi.model.scipy_flight import fly_scipy

from test_cli import run

DATA = Path(beermat_fmi.__file__).parent / "data"
#: a model whose flights of these sets all have the closed form's shape (the paper's c_magnus = 3 does not)
TRUTH = FullParameters().replace(c_magnus=0.3)
TREADMILLS = [(5000, 0), (10000, 0), (10000, 5000), (10500, 5000), (13000, 5000), (15000, -3000), (15000, 0)]


def test_paper_rows_are_the_two_tables_joined():
    with open(DATA / "paper_fit_results.csv") as f:
        fits = list(csv.DictReader(f))
    with open(DATA / "paper_flight_sets.csv") as f:
        sets = {r["set"]: r for r in csv.DictReader(f)}
    rows = tables.paper_rows()
    assert [r.fit for r in rows] == [f["fit"] for f in fits] and len(rows) == 13
    for row, f in zip(rows, fits):
        s = sets[f["set"]]
        assert (row.u_l, row.u_r) == (float(s["u_l_rpm"]), float(s["u_r_rpm"]))
        assert (row.lam, row.lam_err, row.t_i, row.t_i_err) == tuple(
            float(f[k]) for k in ("lambda_per_s", "lambda_err_per_s", "t_i_s", "t_i_err_s"))


def test_a_written_table_reads_back(tmp_path):
    path = tables.write_table(tables.paper_rows(), tmp_path / "t.csv")
    assert tables.read_table(path) == tables.paper_rows()


@pytest.mark.parametrize("edit, message", [
    (lambda rows: [{k: v for k, v in r.items() if k != "u_r_rpm"} for r in rows], "missing column(s) u_r_rpm"),
    (lambda rows: [{**rows[0], "lambda_per_s": "fast"}] + rows[1:], "line 2: lambda_per_s must be a number"),
    (lambda rows: rows[:2] + [{**rows[2], "t_i_err_s": "-0.001"}] + rows[3:], "line 4: t_i_err_s must be > 0"),
    (lambda rows: [{**rows[0], "lambda_err_per_s": "nan"}] + rows[1:], "lambda_err_per_s must be finite"),
    (lambda rows: [{**rows[0], "u_r_rpm": rows[0]["u_l_rpm"]}] + rows[1:], "throws without spin"),
    (lambda rows: rows[:2], "2 row(s); the calibration needs at least 3"),
    (lambda rows: [{**rows[0], "u_r_rpm": str(-float(rows[0]["u_l_rpm"]))}] + rows[1:], "line 2: u_l_rpm = -u_r_rpm"),
    (lambda rows: [{**r, "rms_residual_mm": "2.5"} for r in rows[:2]] + [{**rows[2], "rms_residual_mm": "-1"}]
     + [{**r, "rms_residual_mm": "2.5"} for r in rows[3:]], "line 4: rms_residual_mm must be > 0"),
    (lambda rows: [{**rows[0], "rms_residual_mm": "tiny"}] + [{**r, "rms_residual_mm": ""} for r in rows[1:]],
     "line 2: rms_residual_mm must be a number"),
])
def test_a_bad_table_is_named(tmp_path, edit, message):
    rows = [dict(zip(tables.TABLE_COLUMNS, map(str, (r.fit, r.set, r.lam, r.lam_err, r.t_i, r.t_i_err, r.u_l, r.u_r))))
            for r in tables.paper_rows()]
    rows = edit(rows)
    path = tmp_path / "bad.csv"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(tables.CalibrationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        tables.read_table(path)


def test_a_bad_tables_line_number_counts_its_comment_lines(tmp_path):
    rows = tables.paper_rows()
    path = tables.write_table(rows, tmp_path / "t.csv")
    lines = path.read_text().splitlines()
    bad = lines[3].split(",")
    bad[2] = "fast"                                   # lambda of the third row, line 4 without comments
    path.write_text("\n".join(["# measured by hand", "# 2026", lines[0], "", *lines[1:3], ",".join(bad), *lines[4:]]) + "\n")
    with pytest.raises(tables.CalibrationError, match="t.csv, line 7: lambda_per_s must be a number"):
        tables.read_table(path)


def test_bad_requests_are_named():
    with pytest.raises(tables.CalibrationError, match="distinct names"):
        cal.calibrate(names=("c_bogus",))
    with pytest.raises(tables.CalibrationError, match="give fewer coefficients"):
        cal.calibrate(tables.paper_rows()[:3], names=("c_magnus", "c_lever", "c_dyn"))
    for bad in (dict(height=0.0), dict(theta0=2.0), dict(fps=5.0), dict(window=-1.0)):
        with pytest.raises(tables.CalibrationError):
            cal.Launch(**bad)


@pytest.mark.slow
def test_forward_chain_against_scipy():
    """The simulated lambda, t_i of a set equal those of an independent SciPy (DOP853) flight of the same throw,
    filmed at 500 fps to the landing, the last frame weighted by the part of its interval flown."""
    from beermat_fmi.model.throws import rpm_to_throw
    for u_l, u_r in ((5000, 0), (15000, 0)):
        ours = cal.simulated_fit(TRUTH, u_l, u_r)
        v0, omega0 = rpm_to_throw(u_l, u_r)
        t_eval = np.arange(5001) / 500
        f = fly_scipy(TRUTH, 10.0, InitialConditions(z0=0.98, vx0=v0, vz0=0.0, dpsi0=omega0), floor=True,
                      t_eval=t_eval)
        frames = f.t <= math.floor(f.landing_time * 500) / 500 + 1e-12
        weights = np.ones(int(frames.sum()))
        weights[-1] = f.landing_time * 500 - math.floor(f.landing_time * 500)
        ref = fit_flight(FlightData(f.t[frames], None, f["y"][frames], None), eps_interval=False, weights=weights)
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
    tables.write_table(rows, tmp_path / "mine.csv")
    proc = run("calibrate", "--table", "mine.csv", "--coefficients", "c_lever", "--grid", "1", "--json",
               "--plot", "cal.png", "--validate", cwd=tmp_path)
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
    held_out = out["validation"]["rows"]          # each set predicted without it: within 4 errors, as in sample
    assert [e["fit"] for e in held_out] == ["1", "2", "3", "4"]
    assert all(abs(e["pull_lambda"]) < 4 and abs(e["pull_t_i"]) < 4 for e in held_out), held_out
    assert out["validation"]["chi2_predictive"] > out["validation"]["chi2_in_sample"] > 0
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


@pytest.fixture(scope="module")
def paper_optimum():
    """The weighted calibration's residuals and Jacobian (central differences; one-sided for c_magnus on its
    bound) on the paper's table at the shipped preset's coefficients."""
    from beermat_fmi.model import preset
    p = preset("beer_mat_calibrated")
    rows, names = tables.paper_rows(), list(p.coefficients)
    base = FullParameters().replace(**p.coefficients)

    def simulated(values):
        return cal.simulate_table(base.replace(**dict(zip(names, values))), rows)
    q = np.array([p.coefficients[n] for n in names])
    sim = simulated(q)
    r = outer._residuals(sim, rows, True)
    J = np.empty((r.size, q.size))
    for k in range(q.size):
        h = 1e-4 * max(abs(q[k]), 1e-2)
        up, down = q.copy(), q.copy()
        up[k] += h
        down[k] -= h
        r_up = outer._residuals(simulated(up), rows, True)
        J[:, k] = (r_up - r) / h if q[k] == 0 else (r_up - outer._residuals(simulated(down), rows, True)) / (2 * h)
    free = [k for k, n in enumerate(names) if n != "c_magnus"]
    chi2_dof = r @ r / (r.size - len(free))
    return dict(preset=p, rows=rows, names=names, q=q, sim=sim, r=r, J=J, free=free, chi2_dof=chi2_dof,
                cov=np.linalg.inv(J[:, free].T @ J[:, free]) * chi2_dof, simulated=simulated)


@pytest.mark.slow
def test_the_shipped_preset_is_the_calibrations_optimum(paper_optimum):
    """beer_mat_calibrated's coefficients sit at the weighted calibration's optimum on the paper's table (a
    Gauss-Newton step from them is below a tenth of their errors; c_magnus on its bound 0, pushed below it),
    and their errors and correlation are the Jacobian's."""
    import re
    o = paper_optimum
    p, names, r, J, free, cov = o["preset"], o["names"], o["r"], o["J"], o["free"], o["cov"]
    assert o["q"][names.index("c_magnus")] == 0 and (J[:, names.index("c_magnus")] @ r) > 0   # chi2 rises from 0
    step = -np.linalg.lstsq(J[:, free], r, rcond=None)[0]
    err = np.sqrt(np.diag(cov))
    shipped = np.array([p.coefficient_errors[names[k]] for k in free])
    assert np.all(np.abs(step) < 0.1 * err), (step, err)
    assert err == pytest.approx(shipped, rel=0.1)
    corr = cov / np.outer(err, err)
    for a in range(len(free)):
        for b in range(a):
            assert corr[a, b] == pytest.approx(p.coefficient_correlation[free[a]][free[b]], abs=0.05)
    stated = float(re.search(r"chi2/dof = ([0-9.e+]+)", p.source).group(1))
    assert o["chi2_dof"] == pytest.approx(stated, rel=0.1)


@pytest.mark.slow
def test_the_readmes_calibration_numbers(paper_optimum):
    """Every number the README's calibration section quotes, recomputed at the optimum (the preset's
    coefficients), with the default coefficients, on c_magnus's profile, and by predict --model full."""
    from beermat_fmi.fits.identify import fit_lambda
    from beermat_fmi.model import Disk
    from beermat_fmi.model.throws import rpm_to_throw
    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "calibration.md").read_text().split("## Calibrating the full model", 1)[1].split("\n## ", 1)[0]
    text = " ".join(text.split())
    o = paper_optimum
    rows, sim, cov = o["rows"], o["sim"], o["cov"]
    ratio = np.array([np.divide(*rpm_to_throw(r.u_l, r.u_r)) for r in rows])
    ok = np.isfinite(sim[:, 0])
    lam = fit_lambda(ratio[ok], sim[ok, 0])
    default = cal.simulate_table(FullParameters(), rows)
    good = np.isfinite(default[:, 0])
    dfit = fit_lambda(ratio[good], default[good, 0])
    measured = fit_lambda(ratio, [r.lam for r in rows])
    err = np.sqrt(np.diag(cov))
    q, names, free = o["q"], o["names"], o["free"]
    corr = cov / np.outer(err, err)
    pulls = np.column_stack([(sim[:, 0] - [r.lam for r in rows]) / [r.lam_err for r in rows],
                             (sim[:, 1] - [r.t_i for r in rows]) / [r.t_i_err for r in rows]])
    off = int(np.sum(np.isfinite(pulls).all(1) & (np.abs(pulls) > 3).any(1)))
    t_i_rel = sim[:, 1] / [r.t_i for r in rows] - 1
    above = t_i_rel > 0
    by_fit = {r.fit: s for r, s in zip(rows, sim)}
    shipped = fp.CalibratedCoefficients.shipped()
    full = fp.predict_full(Disk(), *rpm_to_throw(5000, 0), 0.98, shipped)
    from beermat_fmi.fits.predict import Lambdas, prediction
    effective = prediction(Disk(), "beer_mat", *rpm_to_throw(5000, 0), lambdas=Lambdas.paper())
    quoted = [f"{names[k]} = {q[k]:.3f} ± {err[i]:.3f}" for i, k in enumerate(free)] + [
        f"correlations c_lever–c_dyn {corr[0, 1]:.2f}, c_lever–c_drag0 {corr[0, 2]:+.2f}, c_dyn–c_drag0 "
        f"{corr[1, 2]:.2f}".replace("-", "−"),
        f"χ²/dof = {o['chi2_dof']:.3g} on all 13 rows (none loses the shape)",
        f"λ₀ = {lam.lambda0:.1f} ± {lam.lambda0_err:.1f}, λ₁ = {lam.lambda1:.1f} ± {lam.lambda1_err:.1f}",
        f"measured {measured.lambda0:.2f} ± {measured.lambda0_err:.2f}, {measured.lambda1:.2f} ± "
        f"{measured.lambda1_err:.2f}",
        f"λ₀ = {dfit.lambda0:.0f} ± {dfit.lambda0_err:.0f}, λ₁ = {dfit.lambda1:.0f} ± {dfit.lambda1_err:.0f} on the "
        f"{dfit.n} flights".replace("-", "−"),
        f"{off} of 13 rows are off by more than 3 errors (up to {np.nanmax(np.abs(pulls)):.0f}σ)",
        f"on {above.sum()} of the 13 rows, by {100 * t_i_rel[above].min():.0f}–{100 * t_i_rel[above].max():.0f} %, "
        f"pulls up to +{pulls[:, 1].max():.0f}σ",
        ", ".join(f"{by_fit[k][0]:.2f}" for k in ("1", "2", "9")) + " s⁻¹",
        f"τ = {full['tau']:.3f} ± {full['tau_err']:.3f} s against the effective theory's "
        f"{effective['tau']:.3f} ± {effective['tau_err']:.3f} s",
    ]
    missing = [s for s in quoted if s not in text]
    assert missing == [], missing
    assert np.all(np.isfinite(sim))
    # c_magnus's profile interval ends where chi2, the others refitted, has risen by chi2/dof
    import re
    from scipy.optimize import least_squares
    hi = float(re.search(r"its profile-likelihood interval is 0 \.\. ([0-9.]+)", text).group(1))
    r0 = o["r"] @ o["r"]
    refit = least_squares(lambda qo: outer._residuals(o["simulated"]([hi, *qo]), rows, True), q[free],
                          diff_step=cal.DIFF_STEP, max_nfev=15)
    assert 2 * refit.cost - r0 == pytest.approx(o["chi2_dof"], rel=0.15)


@pytest.mark.slow
def test_the_validation_table_is_the_training_fits_prediction():
    """Each row of the leave-one-set-out table: the table flown with the quoted training coefficients (c_magnus
    0) gives the quoted lambda, t_i and held-out pulls; its in-sample pulls are the preset's; chi2 of both."""
    from beermat_fmi.model import preset
    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "calibration.md").read_text().split("## Predictive validation", 1)[1].split("\n## ", 1)[0]
    rows = tables.paper_rows()
    shipped = FullParameters().replace(**preset("beer_mat_calibrated").coefficients)
    in_sample = outer._pulls(cal.simulate_table(shipped, rows), rows)
    lines = [line.replace("−", "-").strip("|").split("|") for line in text.splitlines() if line.startswith("| ")
             and not line.startswith("| row")]
    assert [cells[0].strip() for cells in lines] == [r.fit for r in rows]
    chi2_held = 0.0
    for i, cells in enumerate(lines):
        c_lever, c_dyn, c_drag0, lam, p_lam, p_lam_in, t_i, p_t_i, p_t_i_in = map(float, cells[1:])
        trained = shipped.replace(c_magnus=0.0, c_lever=c_lever, c_dyn=c_dyn, c_drag0=c_drag0)
        sim = cal.simulate_table(trained, [rows[i]])
        pull = outer._pulls(sim, [rows[i]])[0]
        assert sim[0, 0] == pytest.approx(lam, abs=6e-4) and sim[0, 1] == pytest.approx(t_i, abs=6e-5)
        assert pull == pytest.approx([p_lam, p_t_i], abs=0.6) and in_sample[i] == pytest.approx([p_lam_in, p_t_i_in],
                                                                                                  abs=0.6)
        chi2_held += pull @ pull
    import re
    held, inside = map(float, re.search(r"([0-9.e]+) held out against ([0-9.e]+) in sample", text).groups())
    assert chi2_held == pytest.approx(held, rel=0.02) and np.sum(in_sample ** 2) == pytest.approx(inside, rel=0.02)


@pytest.mark.slow
def test_predict_full_flies_the_calibrated_model(tmp_path):
    from beermat_fmi.model import Disk
    from beermat_fmi.model.throws import rpm_to_throw
    shipped = fp.CalibratedCoefficients.shipped()
    v0, omega0 = rpm_to_throw(5000, 0)
    out = fp.predict_full(Disk(), v0, omega0, 0.98, shipped)
    direct = cal.simulated_fit(FullParameters().replace(**shipped.values), 5000, 0)     # the same throw
    assert out["tau"] == pytest.approx(direct.tau, rel=1e-9) and out["t_i"] == pytest.approx(direct.t_i, rel=1e-9)
    # the error: the tau of c_lever moved by its error, against linear propagation of that one coefficient
    one = fp.CalibratedCoefficients(shipped.values, {n: (e if n == "c_lever" else 0.0)
                                                      for n, e in shipped.errors.items()},
                                     shipped.correlation, "c_lever only")
    up, down = (cal.simulated_fit(FullParameters().replace(**{**shipped.values, "c_lever": shipped.values["c_lever"]
                                                               + sign * shipped.errors["c_lever"]}), 5000, 0)
                for sign in (1, -1))
    assert fp.predict_full(Disk(), v0, omega0, 0.98, one)["tau_err"] == pytest.approx(
        abs(up.tau - down.tau) / 2, rel=0.1)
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
    from beermat_fmi.runtime.simulate import simulate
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
    with ProcessPoolExecutor(2, mp_context=flights._process_context()) as pool:
        pooled = cal.simulate_table(truth, rows, pool=pool)
    assert np.array_equal(pooled, cal.simulate_table(truth, rows))


def test_the_covariance_is_scaled_by_chi2_per_degree_of_freedom():
    """A straight line through points scattered 3x wider than their unit weights say: the errors are the
    least-squares errors times sqrt(chi2/dof) (about 3), computed here with numpy's lstsq."""
    t = np.linspace(0.0, 4.0, 25)
    rng = np.random.default_rng(7)
    A = np.stack([np.ones_like(t), t], 1)
    b = 2.0 + 3.0 * t + 3.0 * rng.standard_normal(t.size)

    class Line(outer._Outer):
        def residuals(self, q):
            return A @ np.asarray(q) - b

        def simulate(self, q):
            return A @ np.asarray(q)

        def failures(self, q):
            return {}

    inf = np.full(2, np.inf)
    fit = Line([], ["a", "b"], None, None, True, -inf, inf, None, None).fit([np.array([1.0, 1.0])], 200)
    q, rss = np.linalg.lstsq(A, b, rcond=None)[:2]
    dof = t.size - 2
    expected = np.sqrt(np.diag(np.linalg.inv(A.T @ A)) * rss[0] / dof)
    assert fit.chi2_dof == pytest.approx(rss[0] / dof, rel=1e-6) and fit.chi2_dof > 4
    assert [fit.values["a"], fit.values["b"]] == pytest.approx(q, rel=1e-6)
    assert [fit.errors["a"], fit.errors["b"]] == pytest.approx(expected, rel=1e-4)


def test_a_coefficient_on_its_bound_is_reported_as_the_bound_itself():
    """calibrate printed c_magnus 5.08e-26 for a coefficient held at 0: the value on a bound is the bound."""
    t = np.linspace(0.0, 4.0, 25)
    A = np.stack([np.ones_like(t), t], 1)
    b = -2.0 + 3.0 * t                                 # the intercept wants -2; its range is [0, inf)

    class Line(outer._Outer):
        def residuals(self, q):
            return A @ np.asarray(q) - b

        def simulate(self, q):
            return A @ np.asarray(q)

        def failures(self, q):
            return {}

    fit = Line([], ["a", "b"], None, None, True, np.array([0.0, -np.inf]), np.full(2, np.inf), None, None).fit(
        [np.array([1.0, 1.0])], 200)
    assert fit.values["a"] == 0.0 and fit.at_bounds == ["a"] and fit.errors["a"] is None


def _validation_table() -> dict:
    root = Path(__file__).resolve().parents[1]
    text = (root / "docs" / "calibration.md").read_text().split("## Predictive validation", 1)[1].split("\n## ", 1)[0]
    rows = [line.replace("−", "-").strip("|").split("|") for line in text.splitlines()
            if line.startswith("| ") and not line.startswith("| row")]
    return {cells[0].strip(): [float(c) for c in cells[1:]] for cells in rows}


def test_the_readme_quotes_the_validation_table():
    """The README's held-out and in-sample lambda pulls are the validation table's (which the slow test checks
    against flights), and so is its chi2."""
    import re
    root = Path(__file__).resolve().parents[1]
    readme = " ".join((root / "README.md").read_text().split("What the calibration finds:", 1)[1]
                      .split("\n\n", 1)[0].split()).replace("−", "-")
    table = _validation_table()

    def pull(fit, k):
        return f"{table[fit][k]:+.0f}"
    for fit in ("8", "1", "11"):
        assert f"{pull(fit, 4)} errors off in λ ({pull(fit, 5)} in sample)" in readme or \
            f"{pull(fit, 4)} ({pull(fit, 5)})" in readme, fit
    assert (", ".join(pull(f, 4) for f in ("3a", "3b", "3c")) + " ("
            + ", ".join(pull(f, 5) for f in ("3a", "3b", "3c")) + ")") in readme
    docs = (root / "docs" / "calibration.md").read_text()
    held, inside = re.search(r"χ² of the 26 predicted values: ([0-9.e]+) held out against ([0-9.e]+) in sample",
                             docs).groups()
    assert f"χ² of the 26 values {held} held out, {inside} in sample" in readme
    assert "χ²/dof = 488" in readme and "χ²/dof = 488" in docs


@pytest.mark.slow
def test_the_extensions_numbers():
    from beermat_fmi.model import preset
    """The spin_torque calibration the docs quote: chi2 on all 13 rows and lambda_9/lambda_1 at the quoted
    values (flown with the extension); its held-out chi2 against the shipped calibration's on the same rows."""
    import re
    root = Path(__file__).resolve().parents[1]
    text = " ".join((root / "docs" / "calibration.md").read_text().split("## The missing physics", 1)[1]
                    .split("\n## ", 1)[0].split())
    bullet = text.split("- c_rot = ", 1)[1].split("(not determined)", 1)[0]
    values = {n: float(re.search(rf"{n} = ([0-9.]+)", "c_rot = " + bullet).group(1))
              for n in ("c_rot", "c_lever", "c_dyn", "c_drag0", "c_magnus")}
    rows = tables.paper_rows()
    sim = cal.simulate_table({**FullParameters().flat(), **values}, rows)
    r = outer._residuals(sim, rows, True)
    chi2 = float(re.search(r"χ²/dof = 419 on 21 dof \(χ² ([0-9.e]+)\)", text).group(1))
    assert r @ r == pytest.approx(chi2, rel=0.02) and np.all(np.isfinite(sim))
    by_fit = {row.fit: s for row, s in zip(rows, sim)}
    assert f"λ₉/λ₁ = {by_fit['9'][0] / by_fit['1'][0]:.2f}" in text
    shipped = cal.simulate_table(FullParameters().replace(**preset("beer_mat_calibrated").coefficients), rows)
    measured = {row.fit: row.lam for row in rows}
    assert (f"λ₉/λ₁ is {measured['9'] / measured['1']:.2f} measured, "
            f"{shipped[rows.index(next(r for r in rows if r.fit == '9')), 0] / shipped[0, 0]:.2f} in the calibrated "
            "model") in text
    plain = cal.simulate_table(FullParameters().replace(**{n: v for n, v in values.items() if n != "c_rot"}), rows)
    assert not np.allclose(plain, sim)          # the extension flew
