"""Every derivation check of ``beermat-fmi check`` as a test, and proof that they can fail."""

import numpy as np
import pytest

from beermat_fmi.model import checks


@pytest.mark.slow
@pytest.mark.parametrize("check", checks.CHECKS, ids=lambda c: c.__name__)
def test_check_passes(check):
    results = check()
    for r in results if isinstance(results, list) else [results]:
        assert np.isfinite(r.error), r.name
        assert r.passed, f"{r.name}: {r.error:.3e} vs {r.tolerance:.1e} ({r.detail})"


def test_model_check_detects_a_wrong_sign(monkeypatch):
    original = checks.paper_rhs

    def wrong_magnus(x, wind, P, k, laminar="invariant"):
        return original(x, wind, dict(P, c_magnus=-P["c_magnus"]), k, laminar)
    monkeypatch.setattr(checks, "paper_rhs", wrong_magnus)
    assert not checks.check_model_vs_paper(n=5).passed


def test_lagrangian_check_detects_a_wrong_eom(monkeypatch):
    original = checks.paper_eom

    def wrong(x, F_x, F_theta, F_phi, F_psi, p, k):
        out = original(x, F_x, F_theta, F_phi, F_psi, p, k)
        out[9] *= 1 + 1e-9          # p_theta-dot off by 1e-9
        return out
    monkeypatch.setattr(checks, "paper_eom", wrong)
    assert not checks.check_lagrangian(n=5).passed


def test_failing_and_non_finite_results_do_not_pass():
    assert not checks.CheckResult("x", float("nan"), 1.0).passed
    assert not checks.CheckResult("x", 2.0, 1.0).passed
    assert not checks.CheckResult("x", 0.5, 1.0, at_least=True).passed
    assert "FAIL" in checks.format_table([checks.CheckResult("x", 2.0, 1.0)])


def test_a_count_prints_as_a_count():
    table = checks.format_table([checks.CheckResult("switches", 21.0, 1.0, at_least=True),
                                 checks.CheckResult("error", 2.5e-13, 1e-12)])
    assert "  21  " in table and "2.50e-13" in table and "2.10e+01" not in table
