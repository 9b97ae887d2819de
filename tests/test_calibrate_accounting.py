"""The calibration's accounting: error coverage, rows left out, the shape test, the verdict, leave-one-set-out.

The statistics are checked on a stand-in for the flown table (a smooth closed form of two coefficients, as
fast as arithmetic), so that hundreds of noise draws cost seconds; the shape test and the left-out row also
on the real chain.
"""

import numpy as np
import pytest

from beermat_fmi.fits import calibrate as cal
from beermat_fmi.fits import calibration_flights as flights
from beermat_fmi.fits import calibration_outer as outer
from beermat_fmi.fits.flight_tables import TableRow, paper_rows
from beermat_fmi.model import FullParameters
from beermat_fmi.model.throws import rpm_to_throw

NAMES = ("c_lever", "c_dyn")
TRUE = {"c_lever": 0.6, "c_dyn": 0.35}


def stand_in(params, rows, launch=None, pool=None, **warm_starts):
    """(lambda, t_i, rms) per row: smooth, nonlinear in c_lever, c_dyn, with the rows' v0/omega0 and spin;
    a row whose set is "kink" always has a t_i below a frame (its flight lacks the closed form's shape)."""
    f = params if isinstance(params, dict) else params.flat()
    q0, q1 = f["c_lever"], f["c_dyn"]
    out = []
    for r in rows:
        v0, w = rpm_to_throw(r.u_l, r.u_r)
        x = v0 / w
        t_i = 1e-4 if r.set == "kink" else 0.05 * (1 + q1) / (1 + 3 * x) * q0 ** 0.3
        out.append((q0 * (1 + 300 * x * x) / (1 + q1 * w / 100), t_i, 0.003))
    return np.array(out)


def noisy_rows(rng, rows=None):
    """The paper's 13 rows (treadmills) with the stand-in's values at TRUE plus 1 % / 2 % Gaussian noise."""
    rows = paper_rows() if rows is None else rows
    exact = stand_in(FullParameters().replace(**TRUE), rows)
    return [TableRow(r.fit, r.set, r.u_l, r.u_r, e[0] * (1 + 0.01 * rng.normal()), 0.01 * e[0],
                     e[1] * (1 + 0.02 * rng.normal()), 0.02 * e[1], 0.003) for r, e in zip(rows, exact)]


@pytest.fixture
def stand_in_table(monkeypatch):
    monkeypatch.setattr(flights, "fly_table", stand_in)


def calibrated(rows, **kw):
    return cal.calibrate(rows, NAMES, base=FullParameters(), grid_points=1, workers=1, profile="none", **kw)


def test_errors_cover_68_percent_of_noise_draws(stand_in_table):
    """400 noise draws on the paper's 13 rows (errors 1 % to 7 x apart): the +-1 error intervals of the
    weighted and of the unweighted calibration cover the truth in 60 .. 76 % of the draws (t with 11 dof:
    66 %). The unweighted errors as pinv(J^T J) RSS/dof covered 39 %, 47 %."""
    rng = np.random.default_rng(0)
    hits = {"weighted": [], "unweighted": []}
    for _ in range(400):
        c = calibrated(noisy_rows(rng))
        for key, fit in (("weighted", c.weighted), ("unweighted", c.unweighted)):
            hits[key].append([abs(fit.values[n] - TRUE[n]) <= fit.errors[n] for n in NAMES])
    for key, h in hits.items():
        coverage = np.mean(h, axis=0)
        assert np.all((0.60 <= coverage) & (coverage <= 0.76)), (key, coverage)


def test_a_row_that_loses_the_shape_is_left_out_of_chi2_and_errors(stand_in_table):
    """A row whose flight is a kink at every value: named with its reason in the verdict and the JSON,
    chi2/dof given with and without it, and the values and errors those of the table without it."""
    rng = np.random.default_rng(3)
    rows = noisy_rows(rng)
    kink = TableRow("k", "kink", 10000, 6000, 7.0, 0.1, 0.04, 0.001, 0.003)
    clean, with_kink = calibrated(rows), calibrated(rows + [kink])
    out = with_kink.as_dict()
    assert out["rows_left_out"] == [{"fit": "k", "reason": "t_i = 0.0001 s is shorter than 2 frames: a kink, not "
                                                            "the closed form's onset"}]
    assert out["rows_fitted"] == [r.fit for r in rows] and out["sets"][-1]["fitted"] is False
    assert out["chi2_dof"] == pytest.approx(clean.weighted.chi2_dof, rel=1e-6)
    # counted as a 100 % miss: lambda pull -70, t_i pull -40 on 2 x 14 - 2 dof
    miss = ((7.0 / 0.1) ** 2 + (0.04 / 0.001) ** 2 + clean.weighted.chi2_dof * clean.weighted.dof) / 26
    assert out["chi2_dof_all_rows"] == pytest.approx(miss, rel=1e-3)
    for n in NAMES:
        assert with_kink.weighted.errors[n] == pytest.approx(clean.weighted.errors[n], rel=1e-6)
        assert with_kink.unweighted.errors[n] == pytest.approx(clean.unweighted.errors[n], rel=1e-6)
    line = next(v for v in out["verdict"] if v.startswith("row(s) k left out"))
    assert f"chi2/dof = {clean.weighted.chi2_dof:.3g} on the 13 rows fitted, {miss:.3g} with them" in line


def fake_fit(values, errors, chi2_dof, used, simulated, failures=None):
    n = len(values)
    return outer.OuterFit(values, errors, np.eye(n), chi2_dof, 10, np.array(simulated, float), 1,
                        used=used, failures=failures or {})


def fake_calibration(rows, weighted, all_rows=None):
    ratios = np.array([np.divide(*rpm_to_throw(r.u_l, r.u_r)) for r in rows])
    omega = np.array([rpm_to_throw(r.u_l, r.u_r)[1] for r in rows])
    return cal.Calibration(rows, weighted, None, weighted.simulated, {}, ratios, cal.Launch(), omega, all_rows)


def row(fit, u_l, u_r, lam, t_i):
    return TableRow(fit, fit, u_l, u_r, lam, 0.01 * lam, t_i, 0.02 * t_i)


def test_the_verdict_says_when_left_out_rows_drive_the_optimum():
    rows = [row(str(k), 5000 + 1000 * k, 0, 2.0, 0.05) for k in range(5)]
    sim = [[2.0, 0.05]] * 5
    final = fake_fit({"a": 1.0, "b": 2.0}, {"a": 0.01, "b": 0.1}, 1.2, [0, 1, 2, 3], sim)
    first = fake_fit({"a": 1.38, "b": 2.05}, {"a": 0.02, "b": 0.1}, 420, [0, 1, 2, 3, 4], sim, {4: "why"})
    verdict = fake_calibration(rows, final, first).verdict()
    assert verdict[0].startswith("row(s) 4 left out of the fit and of chi2/dof") and "(4: why)" in verdict[0]
    assert "chi2/dof = 1.2 on the 4 rows fitted, 420 with them counted" in verdict[0]
    assert verdict[1] == ("row(s) 4 drive the all-rows optimum: counted, they move a by +38 sigma from the fit "
                          "without them (the values given here)")          # b moved by 0.5 sigma: not named
    first.values["a"] = 1.015
    assert not any("drive" in v for v in fake_calibration(rows, final, first).verdict())


def test_the_verdict_says_when_the_least_squares_did_not_converge():
    rows = [row(str(k), 5000 + 1000 * k, 0, 2.0, 0.05) for k in range(3)]
    fit = fake_fit({"a": 1.0}, {"a": 0.1}, 1.0, [0, 1, 2], [[2.0, 0.05]] * 3)
    assert fake_calibration(rows, fit).verdict() == []
    fit.converged = False
    assert fake_calibration(rows, fit).verdict() == [
        "the least squares stopped at its limit of evaluations before converging: the values may not be the optimum "
        "(start elsewhere: a finer --grid)"]


def test_the_spin_message_needs_a_table_whose_lambda_hardly_changes_with_the_spin():
    """Sets 1, 2, 9 (v0/omega0 = 0.053 m at 49, 99, 148 rad/s): the missing-physics message where the table's
    lambda spread is small (1.75, 1.83, 1.59) and the model's is not; not where the table's own lambda
    spreads as much as the model's (a table the model made: 2.53, 1.77, 1.40)."""
    treadmills = [(5000, 0), (10000, 0), (15000, 0), (10000, 5000)]
    model = [2.5, 1.8, 1.4, 4.0]
    for table, expected in (([1.75, 1.83, 1.59, 4.6], True), ([2.53, 1.77, 1.40, 4.6], False)):
        rows = [row(str(k), *t, lam, 0.05) for k, (t, lam) in enumerate(zip(treadmills, table))]
        sim = [[m, 0.05] for m in model]
        verdict = fake_calibration(rows, fake_fit({"a": 1.0}, {"a": 0.1}, 30, [0, 1, 2, 3], sim)).verdict()
        assert any(cal.MISSING_PHYSICS in v for v in verdict) is expected, verdict


def test_the_verdict_measures_a_systematic_t_i_excess():
    rows = [row(str(k), 5000 + 1000 * k, 0, 2.0, 0.05) for k in range(8)]
    ratios = [1.09, 1.2, 1.56, 1.3, 1.1, 1.25, 1.4, 0.97]           # 7 of 8 above, by 9 .. 56 %
    sim = [[2.0, 0.05 * f] for f in ratios]
    verdict = fake_calibration(rows, fake_fit({"a": 1.0}, {"a": 0.1}, 30, list(range(8)), sim)).verdict()
    assert ("the calibrated model's t_i is above the table's on 7 of the 8 rows fitted (by 9 .. 56 %, pulls up to "
            "+28 sigma): a systematic excess, not scatter") in verdict, verdict
    assert not any("lambda is" in v for v in verdict)


@pytest.mark.parametrize("lam, t_i, rms, table_rms, problem", [
    (2.0, 0.05, 0.008, 0.0025, None),                              # 3.2 x the table's rms: the shape
    (2.0, 0.05, 0.013, 0.0025, "the fit's rms residual 13 mm exceeds 5 x the filmed flight's 2.5 mm = 12.5 mm"),
    (2.0, 0.05, 0.03, None, "the fit's rms residual 30 mm exceeds 25 mm"),
    (14.2, 5e-5, 0.017, 0.0029, "t_i = 5e-05 s is shorter than 2 frames: a kink, not the closed form's onset"),
    (float("nan"), float("nan"), float("nan"), 0.003, "the closed-form fit of its y(t) fails"),
])
def test_shape_thresholds(lam, t_i, rms, table_rms, problem):
    found = cal.shape_problem(lam, t_i, rms, cal.Launch(), table_rms)
    assert (found is None) if problem is None else found.startswith(problem)


def test_the_paper_tables_degenerate_fits_at_the_default_coefficients_lose_the_shape():
    """At the paper's guessed coefficients sets 2, 6, 7 fit with rms 181, 103, 102 mm and set 4 with t_i ~
    1e-4 s, sets 8, 9 not at all: none has the closed form's shape; sets 1, 3, 5 (rms 6-9 mm) have it."""
    rows = paper_rows()
    failures = cal.shape_failures(cal.fly_table(FullParameters(), rows), rows, cal.Launch())
    lost = {rows[i].fit for i in failures}
    assert {"2", "4", "6", "7", "8", "9"} <= lost and not lost & {"1", "3a", "3b", "3c", "5"}, failures


def test_frames_enter_the_film_continuously():
    """lambda of set 1 over c_lever in steps of 1e-3: the secant slopes change smoothly (with whole frames a
    frame entering the film made one slope in twelve 35 % steeper)."""
    base = FullParameters().replace(c_magnus=0.0, c_lever=0.6, c_dyn=0.375)
    steps = 0.6 * (1 + 1e-3 * np.arange(-12, 13))
    lam = np.array([cal.simulated_fit(base.replace(c_lever=q), 5000, 0).lam for q in steps])
    slopes = np.diff(lam) / np.diff(steps)
    assert slopes.max() / slopes.min() < 1.05, slopes


def test_leave_one_set_out_predicts_each_set_without_it(stand_in_table):
    """Each set's prediction is the same whatever the set's own values (it is not fitted to them); a row
    made 30 % off is predicted further from its value than the in-sample fit puts it, the others within
    3 errors; chi2 held out is at least chi2 in sample."""
    rng = np.random.default_rng(5)
    rows = noisy_rows(rng)
    bad = rows.index(next(r for r in rows if r.fit == "6"))
    off = list(rows)
    off[bad] = TableRow(**{**rows[bad].__dict__, "lam": 1.3 * rows[bad].lam})
    a, b = calibrated(rows, validate=True).validation, calibrated(off, validate=True).validation
    pa = {e["fit"]: e for e in a["rows"]}
    pb = {e["fit"]: e for e in b["rows"]}
    assert pa["6"]["lambda_predicted"] == pytest.approx(pb["6"]["lambda_predicted"], rel=1e-9)
    assert pa["1"]["lambda_predicted"] != pytest.approx(pb["1"]["lambda_predicted"], rel=1e-6)   # 6 trains it
    assert pb["6"]["pull_lambda"] < -20 and pb["6"]["pull_lambda"] < pb["6"]["pull_lambda_in_sample"]
    assert all(abs(e["pull_lambda"]) < 3 and abs(e["pull_t_i"]) < 3 for e in a["rows"])
    assert a["chi2_predictive"] >= a["chi2_in_sample"] and a["residuals"] == 26
    assert [f["set"] for f in a["fits"]] == list(dict.fromkeys(r.set for r in rows))
    assert all("3" not in f["rows_fitted"] for f in a["fits"] if f["set"] == "3")


@pytest.mark.slow
def test_the_real_chain_leaves_out_a_throw_it_cannot_fit():
    """Synthetic table of six sets from known coefficients plus set 4's throw (10000/6000 rpm, a kink at
    these coefficients) with the paper's values: the row is named and left out, the errors within 1.5 x (here:
    5 %) and the values within 0.1 errors of the table's without it."""
    truth = FullParameters().replace(c_magnus=0.0, c_lever=0.6, c_dyn=0.35, c_drag0=0.6)
    rows = cal.synthetic_rows(truth, [(5000, 0), (10000, 5000), (10500, 5000), (13000, 5000), (15000, 0),
                                      (15000, 3000)], seed=3)
    kink = TableRow("4", "4", 10000, 6000, 7.026, 0.101, 0.0394, 0.0009, 0.0029)
    names, base = ("c_lever", "c_dyn", "c_drag0"), FullParameters().replace(c_magnus=0.0)
    clean = cal.calibrate(rows, names, base=base, grid_points=1, workers=2, unweighted=False)
    mixed = cal.calibrate(rows + [kink], names, base=base, grid_points=1, workers=2, unweighted=False)
    out = mixed.as_dict()
    assert [e["fit"] for e in out["rows_left_out"]] == ["4"] and "shorter than 2 frames" in out["rows_left_out"][0]["reason"]
    assert out["chi2_dof"] == pytest.approx(clean.weighted.chi2_dof, rel=0.05) and out["chi2_dof_all_rows"] > 100
    for n in names:
        assert mixed.weighted.errors[n] == pytest.approx(clean.weighted.errors[n], rel=0.05)
        assert abs(mixed.weighted.values[n] - clean.weighted.values[n]) < 0.1 * clean.weighted.errors[n]
    assert any(v.startswith("row(s) 4 left out") for v in out["verdict"])
