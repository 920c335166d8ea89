"""Named protocols (sets of scene overrides applied to every case of a sweep)
and the study's case lists (``--study shallow|deep|all``).

A protocol trades accuracy for cost on every case alike, so that the study's
twelve cases can be compared at a price one machine can pay. ``study`` is the
study's own settings (no override). ``reduced`` applies the demo's trades to
each case (see :func:`bladeseg.config.presets.demo` for what each one costs in
accuracy): half the spanwise width, L_z = 5 h, contacts 4x longer (t_c = 2 ms)
at dt = t_c/25, the blade at 0.4 m/s, a 1.2 mm Verlet skin, the blade started
once the bed is at rest, and the mean-speed recorder on. Together about 230x
fewer particle-steps per pass than the study's settings for the shallow cases.
The error this protocol makes against the study's settings is what the
accuracy study measures (``bladeseg study accuracy``); until that is run on
the study's scale, treat its tau as the protocol's own, not the study's.
"""
from __future__ import annotations

from bladeseg.config.presets import STUDY_CASES

__all__ = ["PROTOCOLS", "STUDIES", "protocol_overrides", "study_presets"]

PROTOCOLS: dict[str, tuple[str, ...]] = {
    "study": (),
    "reduced": (
        "domain.width_over_dL=3.0",
        "domain.length_over_h=5.0",
        "contact.contact_time=0.002",
        "numerics.tc_over_dt=25.0",
        "numerics.skin=0.0012",
        "blade.speed=0.4",
        'preparation.start="rest"',
        "preparation.max_settle_time=2.0",
        "record.mean_speed=true",
    ),
}
"""Protocol name -> scene overrides (``key=value``, as ``--set`` takes them)."""


def _cases(depths) -> tuple[str, ...]:
    return tuple(f"h{d:g}-r{r:g}" for d in depths for r in STUDY_CASES[d][0])


STUDIES: dict[str, tuple[str, ...]] = {
    "shallow": _cases((5.7,)),
    "h11": _cases((11.0,)),
    "deep": _cases((16.3,)),
    "all": _cases(tuple(STUDY_CASES)),
}
"""``--study`` name -> the study's case presets (shallow: the four h = 5.7 d_L cases)."""


def protocol_overrides(name: str) -> tuple[str, ...]:
    """The overrides of protocol ``name`` (ValueError naming the known ones)."""
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(f"unknown protocol {name!r} (one of {', '.join(PROTOCOLS)})") from None


def study_presets(name: str) -> tuple[str, ...]:
    """The preset names of study selection ``name`` (ValueError naming the known ones)."""
    try:
        return STUDIES[name]
    except KeyError:
        raise ValueError(f"unknown study selection {name!r} (one of {', '.join(STUDIES)})") from None
