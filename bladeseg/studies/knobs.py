"""The accuracy study's plan: the knobs it moves (:data:`KNOBS`, the first
value of each is the reference's), the quick mode's base scene, and the scene
of each run (reference seeds first, then one variant per non-reference value).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

from bladeseg import config as S

__all__ = ["Knob", "KNOBS", "sleep_settings", "reference_settings", "QUICK_KNOBS", "QUICK_BASE", "QUICK_BASE_OVERRIDES", "label_value", "parse_value",
           "choose_values", "plan_runs", "scene_for"]


@dataclass(frozen=True)
class Knob:
    """One accuracy knob: a scene key and its values (reference first), for
    the default mode and for ``--quick``."""
    name: str
    key: str
    values: tuple
    quick_values: tuple
    doc: str
    expand: Optional[Callable] = None
    """value -> scene settings, for a knob that sets several keys (default ``{key: value}``)."""

    def settings(self, value) -> dict:
        return self.expand(value) if self.expand else {self.key: value}


SLEEP_KEYS = ("speed", "calm_time", "force_change", "wake_ahead", "wake_behind")
_SLEEP_TERM = re.compile(r"^(" + "|".join(SLEEP_KEYS) + r")([0-9][0-9.]*(?:e-?[0-9]+)?)$")


def sleep_settings(value) -> dict:
    """``off``, ``on`` or ``on+KEYVALUE+...`` (``on+speed3e-3+force_change0.2``:
    the ``[sleep]`` keys in the scene's units; names that fit in folder names) as
    scene settings."""
    text = str(value).strip().lower()
    if text in ("off", "false"):
        return {"effects.sleep": False}
    head, *terms = text.split("+")
    if head not in ("on", "true"):
        raise ValueError(f"sleep value {value!r}: off, on, or on+KEYVALUE+... (for example on+speed3e-3)")
    out = {"effects.sleep": True}
    for term in terms:
        m = _SLEEP_TERM.match(term)
        if not m:
            raise ValueError(f"sleep value {value!r}: {term!r} is not one of {', '.join(SLEEP_KEYS)} followed by a "
                             f"number (for example speed3e-3)")
        out[f"sleep.{m.group(1)}"] = float(m.group(2))
    return out


KNOBS: dict[str, Knob] = {k.name: k for k in (
    Knob("tc_over_dt", "numerics.tc_over_dt", (50.0, 25.0, 10.0), (40.0, 20.0, 10.0),
         "time steps per contact time (dt = t_c / value)"),
    Knob("contact_time", "contact.contact_time", (1e-3, 2e-3, 4e-3), (2e-3, 4e-3),
         "contact time t_c [s]: stiffer (reference), then 2x, 4x softer"),
    Knob("precision", "numerics.precision", ("f64", "f32"), ("f64", "f32"),
         "floating-point precision (positions stay f64); f32 runs in a subprocess"),
    Knob("width", "domain.width_over_dL", (6.0, 3.0), (5.2, 2.6),
         "spanwise period L_x in units of d_L"),
    Knob("normal_clamp", "contact.normal_clamp", (False, True), (False, True),
         "clamp the normal force at zero"),
    Knob("kinematic_mass", "contact.kinematic_mass", ("infinite", "sphere"), ("infinite", "sphere"),
         "m_eff of wall/blade spheres"),
    Knob("sleep", "effects.sleep", ("off", "on"), ("off", "on"),
         "particles at rest sleep (off; on with the [sleep] defaults; on+speed3e-3+force_change0.2...: "
         "other thresholds)", sleep_settings),
)}
QUICK_KNOBS = ("tc_over_dt", "contact_time", "normal_clamp", "kinematic_mass", "precision")
QUICK_BASE = "tiny"
QUICK_BASE_OVERRIDES = {"numerics.skin": 1.2e-3, "domain.width_over_dL": 2.6, "blade.speed": 0.1}
"""``--quick`` runs ``tiny`` with demo's 1.2 mm Verlet skin (and the narrowest
width that skin allows) and the study's blade speed 0.1 m/s. Neighbour
rebuilds cost about the same per simulated second whatever dt is (particles
the blade throws cross the skin in a fixed time); with tiny's 0.4 mm skin and
0.4 m/s blade they dominate, and the time per pass would hardly show what
the time step costs."""


def label_value(v) -> str:
    """A knob value as it appears in labels, tables and the CSV: true/false, %g, text."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def parse_value(text: str):
    """A knob value from the command line: true/false, a number, or text."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(text)
    except ValueError:
        return text.strip()


def choose_values(knobs: Optional[Sequence[str]], values: Optional[dict], quick: bool) -> dict:
    """Knob name -> its values (reference first): ``knobs`` (default: all;
    ``quick``: :data:`QUICK_KNOBS`), each with ``values[name]`` if given, else
    its (quick) defaults. ValueError for an unknown knob or one without a variant."""
    names = list(knobs) if knobs else list(QUICK_KNOBS if quick else KNOBS)
    for k in names:
        if k not in KNOBS:
            raise ValueError(f"unknown knob {k!r}; choose from {', '.join(KNOBS)}")
    values = dict(values or {})
    for k in values:
        if k not in KNOBS:
            raise ValueError(f"unknown knob {k!r} in values; choose from {', '.join(KNOBS)}")
    chosen = {k: tuple(values.get(k) or (KNOBS[k].quick_values if quick else KNOBS[k].values)) for k in names}
    for k, v in chosen.items():
        if len(v) < 2:
            raise ValueError(f"knob {k} needs a reference value and at least one variant, got {list(v)}")
    return chosen


def reference_settings(chosen: dict) -> dict:
    """The scene settings of the reference: every studied knob at its first value."""
    out = {}
    for k, v in chosen.items():
        out.update(KNOBS[k].settings(v[0]))
    return out


def plan_runs(chosen: dict, ref_settings: dict, base_seed: int, seeds: int) -> list:
    """The runs of the study, as dicts (label, role, knob, value, seed,
    settings): ``seeds`` reference seeds, then each knob's other values with
    every other studied knob at its reference value and the first seed."""
    plan = []
    for i in range(seeds):
        plan.append(dict(label=f"reference-seed{i}", role="reference", knob="", value="",
                         seed=base_seed + i, settings=ref_settings))
    for k, vals in chosen.items():
        for v in vals[1:]:
            s = dict(ref_settings)
            s.update(KNOBS[k].settings(v))
            plan.append(dict(label=f"{k}-{label_value(v)}", role="variant", knob=k, value=label_value(v),
                             seed=base_seed, settings=s))
    return plan


def scene_for(base: S.Scene, settings: dict, seed: int, label: str, passes: int, arch: str) -> S.Scene:
    """The scene of one run of the study: ``base`` with ``settings`` (scene keys),
    ``seed``, the name ``<base>.<label>``, ``passes`` and no snapshots, frames or
    checkpoints, on ``arch`` with the runtime's threads."""
    over = dict(settings)
    over.update({"seed": int(seed), "name": f"{base.name}.{label}", "run.passes": int(passes),
                 "run.snapshot_every_passes": 0, "run.frames_every": None,
                 "run.checkpoint_every_passes": 0, "run.checkpoint_every_minutes": 0.0,
                 "numerics.arch": arch, "numerics.threads": None})
    return base.with_overrides(over)
