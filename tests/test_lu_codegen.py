"""The generated straight-line LU of W = I - hd J (fmu_build/lu_codegen.py), compiled and called on its
own, against NumPy's dense solve and against the pivoting rule it stands for."""

import ctypes

import casadi as ca
import numpy as np
import pytest

from beermat_fmi.fmu_build.compiler import compile_shared
from beermat_fmi.fmu_build.lu_codegen import PIVOT_GROWTH, lu_c

N_X = 6
ACTIVE = [1, 2, 4, 5]          # states 0 and 3: passive (no right-hand side depends on them)


def jacobian_function(entries, name):
    """A CasADi Function whose output has exactly the structural non-zeros `entries` (row, column)."""
    syms = ca.SX.sym("a", len(entries))
    J = ca.SX(N_X, N_X)
    for k, (r, c) in enumerate(entries):
        J[r, c] = syms[k]
    return ca.Function(name, [syms], [J])


# two modes with different patterns: the code covers their union; a kinematic row (1 <- 4), a
# dense dynamic block, and passive rows (0 and 3) reading active columns
MODE_A = [(1, 4), (2, 1), (2, 2), (4, 1), (4, 2), (4, 4), (5, 5), (0, 2), (3, 5)]
MODE_B = [(1, 4), (2, 5), (5, 1), (5, 4), (4, 5), (3, 1)]
PATTERN = sorted(set(MODE_A) | set(MODE_B))

EXPORTS = """
__attribute__((visibility("default"))) int test_lu_factor(const double *J, double hd, double *W, double *inv) {
    return model_lu_factor(J, hd, W, inv);
}
__attribute__((visibility("default"))) void test_lu_solve(const double *W, const double *inv, const double *J,
                                                         double hd, const double *b, double scale, double *out) {
    model_lu_solve(W, inv, J, hd, b, scale, out);
}
"""


@pytest.fixture(scope="module")
def lu(tmp_path_factory):
    out = tmp_path_factory.mktemp("lu")
    source = out / "lu.c"
    code = lu_c([jacobian_function(MODE_A, "ja"), jacobian_function(MODE_B, "jb")], N_X, ACTIVE)
    source.write_text(f"#include <math.h>\n{code}\n{EXPORTS}")
    lib_path = out / "lu.so"
    warnings = compile_shared([source], lib_path, [])
    assert warnings == "", warnings
    lib = ctypes.CDLL(str(lib_path))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.test_lu_factor.argtypes = [dp, ctypes.c_double, dp, dp]
    lib.test_lu_factor.restype = ctypes.c_int
    lib.test_lu_solve.argtypes = [dp, dp, dp, ctypes.c_double, dp, ctypes.c_double, dp]
    lib.test_lu_solve.restype = None
    return lib


def ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def random_jacobian(rng, scale=1.0):
    J = np.zeros((N_X, N_X))
    for r, c in PATTERN:
        J[r, c] = scale * rng.normal()
    return J


def factor(lib, J, hd):
    Jc = np.asfortranarray(J).ravel(order="F").copy()       # column-major, as the solver keeps J
    W, inv = np.zeros(len(ACTIVE) ** 2), np.zeros(len(ACTIVE))
    status = lib.test_lu_factor(ptr(Jc), hd, ptr(W), ptr(inv))
    return status, Jc, W, inv


@pytest.mark.parametrize("seed", range(20))
def test_solve_matches_numpy_over_the_full_state(lu, seed):
    rng = np.random.default_rng(seed)
    J, hd, scale = random_jacobian(rng), 0.05, 3.0
    status, Jc, W, inv = factor(lu, J, hd)
    assert status == 0
    b, out = rng.normal(size=N_X), np.zeros(N_X)
    lu.test_lu_solve(ptr(W), ptr(inv), ptr(Jc), hd, ptr(b), scale, ptr(out))
    np.testing.assert_allclose(out, scale * np.linalg.solve(np.eye(N_X) - hd * J, b), rtol=1e-12, atol=1e-14)


def test_the_factors_are_those_of_w_without_row_swaps(lu):
    rng = np.random.default_rng(7)
    J, hd = random_jacobian(rng), 0.1
    status, _, W, inv = factor(lu, J, hd)
    assert status == 0
    na = len(ACTIVE)
    F = W.reshape(na, na, order="F")
    L, U = np.tril(F, -1) + np.eye(na), np.triu(F)
    np.testing.assert_allclose(L @ U, np.eye(na) - hd * J[np.ix_(ACTIVE, ACTIVE)], rtol=0, atol=1e-14)
    np.testing.assert_allclose(inv, 1.0 / np.diag(U), rtol=1e-15)


def first_column_case(ratio):
    """J such that W's first active column is (1, 0, ratio, 0): its pivot 1, an entry `ratio` below it."""
    J = np.zeros((N_X, N_X))
    J[4, 1] = -ratio          # W[4, 1] = 0 - hd J[4, 1] with hd = 1
    J[2, 2] = -1.0            # the rest of W well conditioned
    J[5, 5] = -1.0
    J[4, 4] = -1.0
    return J


@pytest.mark.parametrize("ratio, expected", [(0.5, 0), (-PIVOT_GROWTH * 0.99, 0), (PIVOT_GROWTH * 1.01, 1),
                                             (-PIVOT_GROWTH * 1.01, 1)])
def test_a_pivot_too_small_for_its_column_leaves_w_to_partial_pivoting(lu, ratio, expected):
    status, *_ = factor(lu, first_column_case(ratio), 1.0)
    assert status == expected


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf])
def test_a_zero_or_non_finite_pivot_is_refused(lu, bad):
    J = first_column_case(0.0)
    J[1, 1] = (1.0 - bad) if np.isfinite(bad) else bad      # W[1, 1] = 1 - J[1, 1] = bad (hd = 1)
    status, *_ = factor(lu, J, 1.0)
    assert status == 1


@pytest.mark.parametrize("method, gamma", [("RODAS4", 0.25), ("ROW23", 1.0 / (2.0 + np.sqrt(2.0)))])
def test_rosenbrock_flights_with_and_without_row_swaps_match_the_exact_solution(method, gamma):
    """A stiff oscillator with a passive state: W's first column is (1, gamma h k), so steps with
    gamma h k <= PIVOT_GROWTH take the generated LU and longer ones partial pivoting; both kinds occur,
    and the flight keeps to the exact solution expm(A t) x0."""
    from solver_problems import stiff_oscillator
    from scipy.linalg import expm
    k, c, rtol, atol = 1e6, 1e3, 1e-7, 1e-10
    A = np.array([[0.0, 1.0, 0.0], [-k, -c, 0.0], [1.0, 0.0, 0.0]])
    x0, times = np.array([1.0, 0.0, 0.0]), np.array([1e-3, 1e-2, 0.1, 1.0])
    run = stiff_oscillator().integrate(x0, [k, c], times, method=method, rtol=rtol, atol=atol, log_steps=10 ** 5)
    generated = gamma * run.step_h * k <= PIVOT_GROWTH
    assert generated.sum() >= 10 and (~generated).sum() >= 10
    exact = np.array([expm(A * t) @ x0 for t in times])
    peak = np.abs([expm(A * t) @ x0 for t in np.linspace(0.0, 0.02, 2001)]).max(axis=0)
    assert np.all(np.abs(run.x - exact) <= 100 * (rtol * peak + atol))
