"""The validation cases in f32 give the f64 values (docs/validation.md says so).

f32 narrows velocities, forces and history to 24-bit mantissas (relative
round-off 6e-8 per operation) while overlaps come from f64 positions, so an
analytic comparison (a contact duration, a restitution, an acceleration)
accumulates round-off over a few thousand steps of one smooth contact: far
below the 1e-5 relative (five significant digits) asserted here. Error
measures whose analytic value is 0 (momentum drift, a fitted energy order)
are round-off themselves and are not compared; ``bladeseg validate
--precision f32`` checks them against their own f32 tolerances.
"""
import json
import os
import subprocess
import sys

import pytest

from bladeseg import runtime
from support import validation_checks


# the cases that compare with analytic values (the others check conservation,
# kinematics and bookkeeping, where the measured value is round-off or a flag)
ANALYTIC_CASES = ("impact-equal", "impact-unequal", "impact-wall", "impact-damped", "impact-phases",
                  "slide-to-roll", "incline-roll", "incline-slide", "tangential-spring")


def analytic_comparisons(checks):
    """{(case, quantity): measured} of the checks that compare a measured
    value with a non-zero analytic one under a tolerance."""
    return {(c["case"], c["quantity"]): c["measured"] for c in checks
            if c["expected"] != 0 and c["tolerance"] > 0}


@pytest.mark.long  # CI's f32 pass runs every physics check in f32
def test_f32_gives_the_f64_values_of_the_analytic_cases():
    here = runtime.current().precision
    other = "f32" if here == "f64" else "f64"
    cases = [arg for name in ANALYTIC_CASES for arg in ("--case", name)]
    proc = subprocess.run([sys.executable, "-m", "bladeseg", "validate", "--json", "--precision", other,
                           "--threads", "1", *cases], capture_output=True, text=True, env=dict(os.environ),
                          timeout=600)
    assert proc.returncode in (0, 1), proc.stderr[-3000:]  # 1: a failed check, asserted by validate_test
    theirs = analytic_comparisons(json.loads(proc.stdout))
    ours = analytic_comparisons([c.to_dict() for name in ANALYTIC_CASES for c in validation_checks(name)])
    assert sorted(ours) == sorted(theirs) and len(ours) >= 2 * len(ANALYTIC_CASES)
    for key, value in ours.items():
        assert theirs[key] == pytest.approx(value, rel=1e-5), key
