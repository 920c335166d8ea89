"""The analytic cases of ``bladeseg validate``: each measured quantity must
match its analytic reference within the tolerance its case states and
derives (docstrings of bladeseg.studies.validate_*). Run in the session's
precision: ``python3 -m pytest -q -m physics --precision f32`` runs them in f32."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from bladeseg.studies import validate as V
from support import validation_checks


def _assert_passed(checks):
    assert checks
    for c in checks:
        assert c.passed, (f"{c.case}: {c.quantity}: expected {c.expected:.6g}, measured {c.measured:.6g}, "
                          f"error {c.error:.3g} > tolerance {c.tolerance:.3g} {c.note}")


@pytest.mark.physics
@pytest.mark.parametrize("case", list(V.CASES))
def test_analytic_case(case):
    _assert_passed(list(validation_checks(case)))


@pytest.mark.physics
def test_impact_errors_are_first_order_in_dt():
    """The worst-phase duration and restitution errors (phase_scan) halve with
    each halving of dt: first order, as derived in validate_impacts (a scheme
    or detection of second order would quarter them, a broken one would not
    shrink). The observed ratio log2(err(dt) / err(dt/2)) must lie within
    0.25 of 1: the coefficient of the leading term moves a little with the
    phase grid (steps per contact change where the contact ends)."""
    worst = {}
    for ratio in (25, 50, 100):
        checks = V.phase_scan(tc_over_dt=ratio, phases=10)
        worst[ratio] = [c.error for c in checks]
    for coarse, fine in ((25, 50), (50, 100)):
        orders = np.log2(np.array(worst[coarse]) / np.array(worst[fine]))
        assert np.all(np.abs(orders - 1) < 0.25), (coarse, fine, orders)


def test_damped_impact_tolerance_rejects_a_dropped_gamma_term():
    """A check of the tolerance itself, not of the engine (the engine-level
    rejection of this mutant is in docs/measurements/*-physics-mutations.md):
    without gamma_n^2 in k_n the eps = 0.3 contact would last
    1 / sqrt(1 - (ln eps / pi)^2) = 1.083 t_c. Shortened by the dashpot's
    first-order error (|ln eps| / 2 dt/t_c = 1.2 %, validate_impacts), which
    the phase does not change, it stays outside the duration tolerance of
    impact-damped and impact-phases at t_c/50. (The mutant's restitution,
    eps^1.083 = 0.27, is 9.5 % low; a phase at the far end of the +-4.8 %
    detection error could bring it inside its tolerance, so the duration is
    the check that rejects it at every phase.)"""
    from bladeseg.studies.validate_impacts import duration_tolerance
    eps, dt_tc = 0.3, 1 / 50
    stretch = 1 / math.sqrt(1 - (math.log(eps) / math.pi) ** 2)
    mutant = stretch * (1 - abs(math.log(eps)) / 2 * dt_tc)
    assert mutant - 1 > 2 * duration_tolerance(eps, dt_tc)


def test_check_can_fail():
    assert not V.Check("x", "q", 1.0, 1.1, 0.05).passed
    assert not V.Check("x", "q", 0.9, 0.5, 0.0, at_least=True).passed
    assert not V.Check("x", "q", 1.0, float("nan"), 1.0).passed


def test_table_shows_each_verdict_and_note():
    from bladeseg.cli.validate import format_table
    table = format_table([V.Check("a", "q", 1.0, 1.001, 0.01, note="phase 0.6"),
                          V.Check("b", "q", 1.0, 1.5, 0.01)]).splitlines()
    assert table[1].endswith("pass  (phase 0.6)") and table[2].endswith("FAIL")
    assert table[-1] == "1/2 checks passed"


F32_CASES = ["spin-transfer", "angular-momentum", "momentum", "energy-order", "blade-kinematics", "periodic-history"]
"""Cases whose checks are error measures with analytic value 0 (round-off, conservation
defects, relative errors) or bounds (the energy order): validate_precision_test
compares f32 with f64 only for checks against non-zero analytic values, so these
must pass their own checks in f32."""


@pytest.mark.long
def test_single_precision_passes_the_same_checks():
    """f32 mode (f64 positions, f32 velocities/forces/history) in its own process,
    through the command line; every check of these cases passes. Marked long: CI's
    second pass (``-m physics --precision f32``) runs these cases' checks in f32 already."""
    cmd = [sys.executable, "-m", "bladeseg", "validate", "--precision", "f32", "--json", "--threads", "1"]
    for c in F32_CASES:
        cmd += ["--case", c]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    checks = json.loads(out.stdout[out.stdout.index("["):])
    assert {c["case"] for c in checks} >= {"spin transfer, spinner is the partner",
                                           "angular momentum, oblique sliding impact of spinning spheres"}
    failed = [c for c in checks if not c["passed"]]
    assert not failed, failed
