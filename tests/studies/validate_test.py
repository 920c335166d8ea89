"""The analytic cases of ``bladeseg validate``: each measured quantity must
match its analytic reference within the stated tolerance."""
import pytest

from bladeseg.studies import validate as V


@pytest.mark.parametrize("case", list(V.CASES))
def test_analytic_case(case):
    checks = V.CASES[case]()
    assert checks
    for c in checks:
        assert c.passed, (f"{c.case}: {c.quantity}: expected {c.expected:.6g}, measured {c.measured:.6g}, "
                          f"error {c.error:.3g} > tolerance {c.tolerance:.3g}")


def test_impact_error_shrinks_with_dt():
    errs = []
    for ratio in (25, 50, 100):
        duration, restitution = V.impact(1.0, tc_over_dt=ratio)
        errs.append((duration.error, restitution.error))
    assert errs[2][0] < errs[0][0] and errs[2][1] < errs[0][1]
    assert errs[1][0] < 0.005 and errs[1][1] < 0.005


def test_check_can_fail():
    assert not V.Check("x", "q", 1.0, 1.1, 0.05).passed
    assert not V.Check("x", "q", 0.9, 0.5, 0.0, at_least=True).passed
    assert not V.Check("x", "q", 1.0, float("nan"), 1.0).passed


def test_single_precision_passes_the_same_checks():
    """f32 mode (f64 positions, f32 velocities/forces/history) in its own process."""
    import json
    import subprocess
    import sys
    cases = ["impact-unequal", "impact-wall", "slide-to-roll", "momentum", "blade-kinematics", "periodic-history"]
    cmd = [sys.executable, "-m", "bladeseg", "validate", "--precision", "f32", "--json", "--threads", "1"]
    for c in cases:
        cmd += ["--case", c]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    checks = json.loads(out.stdout[out.stdout.index("["):])
    assert len(checks) >= 2 * len(cases) and all(c["passed"] for c in checks)
