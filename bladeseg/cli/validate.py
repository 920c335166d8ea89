"""``bladeseg validate``: the engine against analytic results (:mod:`bladeseg.studies.validate`)."""
from __future__ import annotations

import difflib
import json

from bladeseg.backends import ARCHES, PRECISIONS
from bladeseg.cli.common import UsageError
from bladeseg.io.jsonsafe import clean_json

__all__ = ["register", "run"]


def register(subparsers):
    p = subparsers.add_parser("validate", help="engine checks against analytic results",
                              exit_notes={1: "a check failed (or the simulation of a case failed)"})
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--case", action="append", help="run only this case (repeatable)")
    p.add_argument("--arch", choices=ARCHES, default="cpu")
    p.add_argument("--precision", choices=PRECISIONS, default="f64")
    p.add_argument("--threads", type=int, default=None)
    p.set_defaults(handler=run)


def run(args) -> int:
    """Exit status 1 when any check fails."""
    from bladeseg.studies import validate as V
    names = args.case or None
    unknown = [n for n in names or () if n not in V.CASES]
    if unknown:
        guess = difflib.get_close_matches(unknown[0], list(V.CASES), n=1)
        hint = f"; did you mean {guess[0]!r}?" if guess else ""
        raise UsageError(f"unknown validation case {unknown[0]!r}{hint} (cases: {', '.join(V.CASES)})")
    from bladeseg import runtime
    runtime.init(arch=args.arch, precision=args.precision, threads=args.threads)
    checks = V.run_all(names)
    if args.json:
        print(json.dumps([clean_json(c.to_dict()) for c in checks], indent=2))
    else:
        print(format_table(checks))
    return 1 if any(not c.passed for c in checks) else 0


def format_table(checks) -> str:
    """One line per check (expected, measured, error, tolerance, pass/FAIL, and
    the check's note, e.g. the phase of a worst case) and the count passed."""
    width = max([len(f"{c.case}: {c.quantity}") for c in checks] + [10])
    lines = [f"{'check'.ljust(width)}  {'expected':>12}  {'measured':>12}  {'error':>9}  {'tolerance':>9}  result"]
    for c in checks:
        label = f"{c.case}: {c.quantity}".ljust(width)
        note = getattr(c, "note", "")
        lines.append(f"{label}  {c.expected:12.6g}  {c.measured:12.6g}  {c.error:9.3g}  {c.tolerance:9.3g}  "
                     f"{'pass' if c.passed else 'FAIL'}" + (f"  ({note})" if note else ""))
    n_fail = sum(not c.passed for c in checks)
    lines.append(f"{len(checks) - n_fail}/{len(checks)} checks passed")
    return "\n".join(lines)
