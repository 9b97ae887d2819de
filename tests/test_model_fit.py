"""identify --model: any OdeModel's parameters and start values from data, against independent oracles: SciPy
least_squares on solve_ivp of the same equations written in NumPy, closed forms, and pulls over noise draws."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from beermat_fmi.fits.model_data import DataError, ModelData, read_model_data, write_model_data
from beermat_fmi.fits.model_fit import fit_model
from beermat_fmi.fits.model_profiles import profile_interval

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
VDP, BALL, CART = (f"{EXAMPLES / f}:model" for f in ("own_model_vdp.py", "own_model_bouncing_ball.py",
                                                     "own_model_cart_pendulum.py"))
T_VDP = np.arange(0.0, 5.0001, 0.01)


def vdp_numpy(t, mu, x0, v0=0.0):
    """x(t) of x'' = mu (1 - x^2) x' - x by SciPy (the equations typed here)."""
    sol = solve_ivp(lambda _, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]], (t[0], t[-1]), [x0, v0], t_eval=t,
                    method="DOP853", rtol=1e-11, atol=1e-12)
    return sol.y[0]


def vdp_data(seed, mu=5.0, x0=2.0, sigma=0.04, meta=None):
    rng = np.random.default_rng(seed)
    x = vdp_numpy(T_VDP, mu, x0) + rng.normal(0, sigma, T_VDP.size)
    return ModelData(T_VDP, {"x": x}, {"mu": 4.5, **(meta or {})}, f"vdp{seed}")


def scipy_vdp_fit(data: ModelData):
    """The oracle: single shooting by SciPy least_squares over (mu, x0) of solve_ivp."""
    x = data.columns["x"]
    res = least_squares(lambda q: vdp_numpy(data.t, q[0], q[1]) - x, [4.5, 2.0], x_scale=[1.0, 0.1],
                        xtol=1e-12, ftol=1e-12)
    J = res.jac
    cov = np.linalg.inv(J.T @ J) * (res.fun @ res.fun) / (x.size - 2)
    return res.x, np.sqrt(np.diag(cov))


def test_van_der_pol_mu_and_x0_agree_with_scipy_single_shooting():
    data = vdp_data(seed=1)
    fit = fit_model(VDP, [data], ["mu", "x"])
    (mu, x0), (mu_err, x0_err) = scipy_vdp_fit(data)
    assert fit.parameters["mu"] == pytest.approx(mu, abs=0.05 * mu_err)
    assert fit.starts[0]["x"] == pytest.approx(x0, abs=0.05 * x0_err)
    assert fit.parameter_errors["mu"] == pytest.approx(mu_err, rel=0.05)
    assert fit.start_errors[0]["x"] == pytest.approx(x0_err, rel=0.05)
    assert abs(fit.parameters["mu"] - 5.0) < 3 * fit.parameter_errors["mu"]
    assert fit.warnings == [] and 0.8 < fit.chi2_dof < 1.2        # the noise estimated from the data's differences


@pytest.mark.slow
def test_van_der_pol_pulls_over_noise_draws_have_unit_spread():
    """(fit - truth) / error over 30 draws at 2 % noise: mean near 0, standard deviation within 0.7 - 1.3."""
    pulls = []
    for seed in range(30):
        fit = fit_model(VDP, [vdp_data(seed + 100)], ["mu", "x"])
        pulls.append([(fit.parameters["mu"] - 5.0) / fit.parameter_errors["mu"],
                      (fit.starts[0]["x"] - 2.0) / fit.start_errors[0]["x"]])
    pulls = np.array(pulls)
    assert np.all(0.7 < pulls.std(axis=0, ddof=1)) and np.all(pulls.std(axis=0, ddof=1) < 1.3), pulls.std(axis=0)
    assert np.all(np.abs(pulls.mean(axis=0)) < 3 / math.sqrt(30) * 1.3)


def test_a_declared_noise_is_used_and_a_misfit_is_said():
    data = vdp_data(seed=2, meta={"noise": 0.04})
    fit = fit_model(VDP, [data], ["mu"])
    assert fit.noise[0]["x"] == 0.04 and 0.8 < fit.chi2_dof < 1.2 and fit.warnings == []
    wrong = vdp_data(seed=2, sigma=0.2, meta={"noise": 0.04})           # 5x the declared noise
    fit = fit_model(VDP, [wrong], ["mu"])
    assert any("the model misses the data" in w for w in fit.warnings)


def test_profile_interval_equals_the_gauss_newton_error_for_a_well_determined_value():
    fit = fit_model(VDP, [vdp_data(seed=3)], ["mu"])
    lo, hi = profile_interval(fit, "mu")
    err = fit.parameter_errors["mu"]
    assert lo == pytest.approx(fit.parameters["mu"] - err, abs=0.1 * err)
    assert hi == pytest.approx(fit.parameters["mu"] + err, abs=0.1 * err)


# ---- the bouncing ball: events inside the fit ----

G, E_TRUE, V_MIN = 9.81, 0.7, 0.1


def ball_closed_form(t, e, h0=1.0):
    """h(t) of the ball dropped from h0, rebounding with -e v, resting once a rebound is below V_MIN."""
    out = np.zeros_like(t)
    t0, h, v = 0.0, h0, 0.0
    while True:
        fall = (v + math.sqrt(v * v + 2 * G * h)) / G
        m = (t >= t0) & (t < t0 + fall)
        out[m] = h + v * (t[m] - t0) - G / 2 * (t[m] - t0) ** 2
        t0, rebound = t0 + fall, e * (G * fall - v)
        if rebound < V_MIN or t0 > t[-1]:
            out[t >= t0] = 0.0
            return out
        h, v = 0.0, rebound


def ball_scipy(t, e, h0=1.0):
    """The same ball by SciPy solve_ivp with a terminal floor event, restarted after each reset."""
    out, t0, y = np.zeros_like(t), 0.0, [h0, 0.0]
    floor = lambda _, s: s[0]                                       # noqa: E731
    floor.terminal, floor.direction = True, -1
    while t0 < t[-1]:
        sol = solve_ivp(lambda _, s: [s[1], -G], (t0, t[-1]), y, events=floor, dense_output=True, rtol=1e-12,
                        atol=1e-12)
        end = sol.t_events[0][0] if sol.t_events[0].size else t[-1]
        m = (t >= t0) & (t <= end)
        out[m] = sol.sol(t[m])[0]
        rebound = -e * sol.y_events[0][0][1] if sol.t_events[0].size else None
        if rebound is None or rebound < V_MIN:
            out[t > end] = 0.0
            break
        t0, y = end, [0.0, rebound]
    return out


def test_the_bouncing_balls_restitution_from_its_heights():
    t = np.arange(0.0, 3.0001, 0.01)
    rng = np.random.default_rng(5)
    assert np.max(np.abs(ball_scipy(t, E_TRUE) - ball_closed_form(t, E_TRUE))) < 1e-9   # the two references agree
    h = ball_closed_form(t, E_TRUE) + rng.normal(0, 0.002, t.size)
    fit = fit_model(BALL, [ModelData(t, {"h": h}, {"e": 0.6, "noise": 0.002})], ["e"])
    e, err = fit.parameters["e"], fit.parameter_errors["e"]
    assert abs(e - E_TRUE) < 3 * err and err < 1e-3
    oracle = least_squares(lambda q: ball_scipy(t, q[0]) - h, [0.69], diff_step=1e-6)
    assert e == pytest.approx(oracle.x[0], abs=0.2 * err)
    bounces = [tau for tau, _, kind in fit.flights[0].events if kind == "reset"]
    assert len(bounces) >= 8 and bounces[0] == pytest.approx(math.sqrt(2 / G), abs=1e-9)


# ---- the cart pendulum: friction from its angle ----

def cart_numpy(t, b, M=1.0, m=0.2, l=0.5, F=0.0, theta0=0.3):
    def f(_, s):
        x, th, v, w = s
        sn, c = math.sin(th), math.cos(th)
        a = (F + m * sn * (l * w * w + G * c) + b * c * w / l) / (M + m * sn * sn)
        return [v, w, a, -(a * c + G * sn) / l - b * w / (m * l * l)]
    return solve_ivp(f, (t[0], t[-1]), [0.0, theta0, 0.0, 0.0], t_eval=t, method="DOP853", rtol=1e-11,
                     atol=1e-12).y[1]


def test_the_cart_pendulums_friction_from_its_angle():
    t = np.arange(0.0, 4.0001, 0.01)
    rng = np.random.default_rng(7)
    theta = cart_numpy(t, 0.02) + rng.normal(0, 0.002, t.size)
    fit = fit_model(CART, [ModelData(t, {"theta": theta}, {"b": 0.01})], ["b"])
    b, err = fit.parameters["b"], fit.parameter_errors["b"]
    oracle = least_squares(lambda q: cart_numpy(t, q[0]) - theta, [0.01], diff_step=1e-4)
    assert abs(b - 0.02) < 3 * err and err < 0.1 * 0.02
    assert b == pytest.approx(oracle.x[0], abs=0.1 * err)


# ---- the data file and mistakes ----

def test_data_files_are_read_and_mistakes_named_with_their_line(tmp_path):
    path = write_model_data(tmp_path / "a.csv", T_VDP[:5], {"x": np.arange(5.0)}, {"mu": 3.0, "noise": 0.1})
    data = read_model_data(path)
    assert data.meta == {"mu": 3.0, "noise": 0.1} and data.noise("x") == 0.1 and data.t.size == 5
    bad = tmp_path / "bad.csv"
    bad.write_text("# mu: 3\ntime,x\n0,1\n0.1,oops\n0.2,3\n")
    with pytest.raises(DataError, match=r"bad.csv:4: x = 'oops' is not a number"):
        read_model_data(bad)
    bad.write_text("t,x\n0,1\n0.1,2\n0.2,3\n")
    with pytest.raises(DataError, match=r"bad.csv:1: no column 'time'"):
        read_model_data(bad)
    bad.write_text("time,x\n0,1\n0.2,2\n0.1,3\n")
    with pytest.raises(DataError, match=r"time must increase; row 3"):
        read_model_data(bad)
    data = ModelData(T_VDP[:20], {"y": np.zeros(20)}, {}, "mine")
    with pytest.raises(DataError, match=r"mine: column 'y' is no state or output of VanDerPol; valid: x, v"):
        fit_model(VDP, [data], ["mu"])
    data = ModelData(T_VDP[:20], {"x": np.zeros(20)}, {"muu": 2.0}, "mine")
    with pytest.raises(DataError, match=r"'# muu' is no parameter, start value, input or option of VanDerPol"):
        fit_model(VDP, [data], ["mu"])
    with pytest.raises(ValueError, match=r"'nu': no parameter or settable start value of VanDerPol"):
        fit_model(VDP, [vdp_data(0)], ["nu"])


def test_a_value_on_its_bound_is_warned():
    data = vdp_data(seed=4, mu=-0.3)                             # beyond mu's lower bound 0
    fit = fit_model(VDP, [ModelData(data.t, data.columns, {"mu": 0.5}, "at-bound")], ["mu"])
    assert any("mu = " in w and "lies on its bound" in w for w in fit.warnings)


@pytest.mark.slow
def test_identify_model_recovers_mu_from_a_noisy_fmu_flight(tmp_path):
    """The README's call on a flight the FMU made (mu = 12, 1 % noise over 5 s)."""
    import fmpy
    run = dict(capture_output=True, text=True, cwd=tmp_path, timeout=600)
    build = subprocess.run([sys.executable, "-m", "beermat_fmi", "build", "--model", VDP, "--out", "build",
                            "--fmi-version", "3", "--platforms", "native"], **run)
    assert build.returncode == 0, build.stderr
    r = fmpy.simulate_fmu(str(tmp_path / "build" / "VanDerPol-fmi3.fmu"), stop_time=5.0, output_interval=0.01,
                          start_values={"mu": 12.0, "rtol": 1e-10, "atol": 1e-12}, output=["x"])
    rng = np.random.default_rng(11)
    x = r["x"] + rng.normal(0, 0.01 * np.max(np.abs(r["x"])), r["x"].size)
    write_model_data(tmp_path / "data.csv", r["time"], {"x": x}, {"mu": 10.0})
    proc = subprocess.run([sys.executable, "-m", "beermat_fmi", "identify", "--model", VDP, "data.csv", "--fit", "mu",
                           "--json", "--check-fmu"], **run)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert abs(out["mu"] - 12.0) < 3 * out["mu_err"] and out["mu_err"] < 0.05 * 12.0
    check = out["fmu_check"][0]["x"]
    assert check["rms_data"] == pytest.approx(out["rms"]["x"][0], rel=0.01) and check["max_from_fit"] < 1e-6


def test_charts_change_inside_the_fit_as_the_fmu_changes_them():
    """The spherical pendulum (two charts) through the bottom pole: g and a start rate from x, y, z."""
    from test_two_charts import cartesian, start_cartesian
    t = np.arange(0.0, 3.0001, 0.01)
    start = dict(theta0=2.2, phi0=0.3, dtheta0=0.5, dphi0=0.4)
    ref = cartesian(3.0, *start_cartesian(**start), t)
    rng = np.random.default_rng(0)
    data = ModelData(t, {n: ref[i] + rng.normal(0, 0.002, t.size) for i, n in enumerate("xyz")},
                     {**start, "g": 9.0, "noise": 0.002}, "pendulum")
    fit = fit_model(f"{EXAMPLES / 'own_model_two_charts.py'}:model", [data], ["g", "dphi0"])
    assert abs(fit.parameters["g"] - 9.81) < 3 * fit.parameter_errors["g"] < 0.01
    assert abs(fit.starts[0]["dphi0"] - 0.4) < 3 * fit.start_errors[0]["dphi0"]
    assert set(fit.flights[0].node_charts()) == {0, 1} and 0.7 < fit.chi2_dof < 1.3


def test_start_guesses_and_held_values_are_checked():
    data = vdp_data(seed=6)
    with pytest.raises(ValueError, match=r"'x' is not fitted \(hold a value with fix\)"):
        fit_model(VDP, [data], ["mu"], start={"x": 1.0})
    with pytest.raises(ValueError, match=r"'mu': both fitted and held fixed"):
        fit_model(VDP, [data], ["mu"], fixed={"mu": 3.0})
    held = fit_model(VDP, [data], ["mu"], fixed={"x": 2.0}, start={"mu": 4.8})
    assert abs(held.parameters["mu"] - 5.0) < 3 * held.parameter_errors["mu"]
    assert held.values[0]["x"] == 2.0


def test_identify_model_through_the_command_line(tmp_path):
    """identify --model prints the values with errors and profile intervals; its JSON has them too."""
    data = vdp_data(seed=7)
    write_model_data(tmp_path / "d.csv", data.t, data.columns, {"mu": 4.5})
    args = [sys.executable, "-m", "beermat_fmi", "identify", "--model", VDP, "d.csv", "--fit", "mu", "--profile", "mu"]
    text = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert text.returncode == 0, text.stderr
    m = re.search(r"mu = (\S+) \+- (\S+)  \(profile interval (\S+) \.\. (\S+)\)", text.stdout)
    mu, err, lo, hi = map(float, m.groups())
    assert abs(mu - 5.0) < 4 * err and lo == pytest.approx(mu - err, abs=0.2 * err) and hi == pytest.approx(mu + err, abs=0.2 * err)
    out = json.loads(subprocess.run(args + ["--json"], capture_output=True, text=True, cwd=tmp_path,
                                    timeout=600).stdout)
    lo, hi = out["mu_interval"]
    assert lo < out["mu"] < hi and hi - lo == pytest.approx(2 * out["mu_err"], rel=0.1)
    bad = subprocess.run(args[:-2] + ["--start", "x=1"], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert bad.returncode == 2 and "'x' is not fitted" in bad.stderr and "Traceback" not in bad.stderr
