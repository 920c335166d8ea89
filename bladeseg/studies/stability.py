"""The hard-case matrix: ``bladeseg study stability``.

Each case is a small system pushed to one edge of what the engine is meant
to do. It either runs and stays within bounds stated beforehand from its
parameters, or the scene's checks refuse it up front with the reason (the
message starts with the key to change). Every case reports the same limits:
the largest contact overlap (over ``d_S``, unless it says otherwise), the
largest speed (over a speed scale it states), an energy drift or gain
(relative, where a conservation law or a passive system bounds it), the
steps it ran and its wall time, and a verdict: ``stable``, ``refused``,
``out of bounds`` (it ran, some limit broke its bound) or ``failed`` (the
engine stopped with an error).

Where the bounds come from:

* bed-and-blade cases: :mod:`~bladeseg.studies.stability_scenes`;
* free-sphere cases (energy drift against dt, periodic crossings at speed,
  initial overlaps, f32 in a 10 m box): :mod:`~bladeseg.studies.stability_free`;
* how a limit is measured: :mod:`~bladeseg.studies.stability_measure`.

Quick mode (``--quick``) drives the blade for a quarter pass instead of one
and relaxes for fewer contact times; everything else is the same. One
process holds one precision, so the f32 case runs in a worker process
(``python -m bladeseg.studies.stability worker CASE [quick]``) unless the
running precision is f32 already.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Callable

from bladeseg.errors import SimulationError
from bladeseg.studies import stability_free as F
from bladeseg.studies import stability_scenes as B
from bladeseg.studies.stability_measure import Outcome

__all__ = ["CASES", "Case", "run_case", "run_cases", "case_names", "as_expected"]

SMALL_BOX = ["record.region_behind=0.02", "record.region_ahead=0.02", "effects.blade=false"]
"""A column of the bed's full depth in a box two neighbour cells long: no blade
(there is no room for one), a blade window that fits."""


@dataclass(frozen=True)
class Case:
    """One hard case: ``run(quick)`` returns its :class:`Outcome` (or raises
    :class:`~bladeseg.studies.stability_scenes.Refused`); ``expect`` is what it
    should do (``stable`` or ``refused``, with the refusing ``key``)."""
    name: str
    what: str
    run: Callable[[bool], Outcome]
    expect: str = "stable"
    key: str = ""
    precision: str | None = None


def bed(name, what, overrides, full_passes=1.0, settle=False, stiffen=None, quick=None, **kwargs) -> Callable:
    """A bed case's runner: ``settle`` its own bed for the scene's rest check
    (twice the insertion grid's free-fall time) plus 0.2 s of ring-down
    (quick: the rest check only), else load the shared settled ``tiny`` bed (relaxed under
    ``stiffen`` = the case's contact time when it is stiffer). ``quick``:
    (overrides, keyword arguments) that replace the case's in quick mode."""
    def run(is_quick: bool) -> Outcome:
        passes = full_passes / 4 if is_quick else full_passes
        chosen, options = (quick if (is_quick and quick) else (overrides, kwargs))
        own = None
        if settle:
            scene, _ = B.case_scene(chosen)
            own = scene.rest_check_after + (0.0 if is_quick else 0.2)
        return B.run_bed_case(name, what, chosen, passes, settle=own, stiffen=stiffen, **options)
    return run


def column(depth_over_dL: float, quick: bool) -> tuple:
    """(overrides, options) of an overburden case: a column of the bed's full
    depth in a box two neighbour cells wide and long (L_x = 2.3 d_L, L_z =
    19.2-19.6 mm), t_c = 1 ms, no blade. Quick: a column 4 d_L deep under
    ``g depth / 4 d_L``, the same weight per area at the bottom (the
    hydrostatic ``phi rho g h`` of a periodic box without side walls) and the
    same free-fall speed onto the bed, settled in a quarter of the time."""
    depth = 4.0 if quick else depth_over_dL
    length = 0.6 if quick else {16.3: 0.15, 30.0: 0.08}[depth_over_dL]
    window = min(0.3, length / 2)
    overrides = [f"bed.depth_over_dL={depth:g}", f"domain.length_over_h={length:g}",
                 f"record.trajectory_window=[0.0,{window:g}]", "contact.contact_time=1e-3"] + SMALL_BOX
    return overrides, ({"gravity_scale": depth_over_dL / depth} if quick else {})


def _cases() -> list[Case]:
    c = []

    def add(name, what, run=None, expect="stable", key="", precision=None, **bed_kwargs):
        c.append(Case(name, what, run or bed(name, what, **bed_kwargs), expect, key, precision))

    add("dt-tc10", "tiny bed and blade, dt = t_c/10", overrides=["numerics.tc_over_dt=10"])
    add("dt-tc5", "tiny bed and blade, dt = t_c/5 (the coarsest step allowed)", overrides=["numerics.tc_over_dt=5"])
    add("dt-tc4", "dt = t_c/4: below five steps per contact", overrides=["numerics.tc_over_dt=4"],
        expect="refused", key="numerics.tc_over_dt")
    add("size-ratio-5", "d_L/d_S = 5 (d_S = 1.6 mm, c_L = 0.95), t_c = 0.7 ms, settled and driven",
        overrides=["bed.d_small=1.6e-3", "bed.large_fraction=0.95", "contact.contact_time=0.7e-3"], settle=True)
    add("size-ratio-10", "d_L/d_S = 10 (d_S = 0.8 mm, c_L = 0.98, 1 mm blade spheres, L_z = 2.5 h), t_c = 0.5 ms",
        overrides=["bed.d_small=0.8e-3", "bed.large_fraction=0.98", "numerics.skin=0.2e-3", "blade.diameter=1.0e-3",
                   "domain.length_over_h=2.5", "record.trajectory_window=[0.5,1.2]", "contact.contact_time=0.5e-3"],
        expect="refused", key="contact.contact_time")
    for depth in (16.3, 30.0):
        add(f"overburden-{depth:g}", f"the bottom of a bed {depth:g} d_L deep: a column in a 2.3 d_L x 19.6 mm box, "
            f"t_c = 1 ms, no blade (quick: 4 d_L under g x {depth / 4:g})",
            overrides=column(depth, False)[0], quick=column(depth, True), settle=True)
    add("blade-1ms", "blade at 1 m/s, t_c = 1 ms, headroom (2 v_b)^2/2g + d_L",
        overrides=["blade.speed=1.0", "contact.contact_time=1e-3"], stiffen=1e-3, headroom=B.blade_headroom)
    add("blade-1ms-soft", "blade at 1 m/s with the tiny preset's t_c = 4 ms",
        overrides=["blade.speed=1.0", "domain.headroom=0.22"], expect="refused", key="contact.contact_time")
    add("blade-5ms", "blade at 5 m/s, t_c = 0.5 ms, headroom (2 v_b)^2/2g + d_L = 5.1 m",
        overrides=["blade.speed=5.0", "contact.contact_time=0.5e-3"], stiffen=0.5e-3, headroom=B.blade_headroom)
    add("elastic-gas", "125 spheres, epsilon = 1, mu = 0: energy drift at t_c/dt = 25, 50, 100",
        run=lambda quick: F.elastic_gas("elastic-gas", "", quick))
    add("periodic-fast", "64 spheres at ~3 m/s (up to 10) crossing x and z in a 21 mm box",
        run=lambda quick: F.periodic_crossing("periodic-fast", "", quick))
    add("initial-overlap-20", "64 spheres overlapping by 10-20 % of d, relaxed with friction and rotation",
        run=lambda quick: F.initial_overlaps("initial-overlap-20", "", quick))
    add("f32-10m", "f32, L_z = 10 m: a sphere at rest on a wall sphere and a collision across z = L_z",
        run=lambda quick: F.far_domain("f32-10m", "", quick), precision="f32")
    add("near-zero-gravity", "tiny bed, g / 1000 once the blade starts, headroom 2 v_b T + d_L",
        overrides=[], gravity_scale=1e-3, headroom=B.weightless_headroom)
    add("blade-above-bed", "blade taller than the bed (h/h_b = 0.8)", overrides=["blade.height_ratio=0.8"],
        expect="refused", key="blade.height_ratio")
    add("polydispersity-30", "diameters uniform in [0.7 d, 1.3 d] (L_x = 2.7 d_L, t_c = 3 ms), settled and driven",
        overrides=["bed.polydispersity=0.3", "domain.width_over_dL=2.7", "contact.contact_time=3e-3"], settle=True)
    return c


CASES: dict[str, Case] = {case.name: case for case in _cases()}


def case_names() -> list[str]:
    return list(CASES)


def _in_worker(case: Case, quick: bool) -> Outcome:
    from bladeseg.studies.stability_report import outcome_from_dict
    from bladeseg.studies.worker import run_worker
    got = run_worker("bladeseg.studies.stability", [case.name, case.precision] + (["quick"] if quick else []))
    return outcome_from_dict(got)


def run_case(name: str, quick: bool = False) -> Outcome:
    """Run one case; its verdict, limits and wall time (everything it did,
    engine construction and kernel compilation included)."""
    from bladeseg import runtime
    case = CASES[name]
    t0 = time.perf_counter()
    try:
        if case.precision and runtime.ensure_init().precision != case.precision:
            out = _in_worker(case, quick)
        else:
            out = case.run(quick)
    except B.Refused as err:
        out = Outcome(case.name, case.what, "refused", reason=str(err))
    except SimulationError as err:
        out = Outcome(case.name, case.what, "failed", reason=str(err))
    out.what = case.what
    out.wall_seconds = time.perf_counter() - t0
    return out


def run_cases(names=None, quick: bool = False, progress=None) -> list[Outcome]:
    """Run the named cases (default: all) in order; ``progress(outcome)`` after each."""
    outcomes = []
    for name in names or CASES:
        out = run_case(name, quick)
        outcomes.append(out)
        if progress:
            progress(out)
    return outcomes


def as_expected(out: Outcome) -> bool:
    """Whether a case did what the matrix expects of it: stable, or refused
    with a reason that starts with the key to change."""
    case = CASES[out.case]
    if out.verdict != case.expect:
        return False
    return case.expect != "refused" or out.reason.startswith(case.key)


def _work(args) -> dict:
    """Worker: ``CASE PRECISION [quick]`` -> the outcome as a dict."""
    from bladeseg import runtime
    name, precision = args[0], args[1]
    runtime.init(precision=precision)
    return CASES[name].run("quick" in args[2:]).to_dict()


if __name__ == "__main__":
    from bladeseg.studies.worker import serve
    sys.exit(serve(sys.argv[1:], _work, "bladeseg study stability --case f32-10m"))
