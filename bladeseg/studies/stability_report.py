"""The stability matrix as a Markdown table and as JSON
(:mod:`bladeseg.studies.stability`).

One row per case: max overlap (/ d_S unless the bound says otherwise),
largest speed (/ the case's speed scale), energy drift or gain (relative),
steps, wall seconds, verdict. Each measured limit is followed by its bound in
brackets; a dash where the case has no such limit. Below the table, every
case's further checks and its reason (refusals, broken bounds)."""
from __future__ import annotations

import json
from pathlib import Path

from bladeseg.io.atomic import atomic_text
from bladeseg.io.jsonsafe import clean_json
from bladeseg.studies.stability_measure import Limit, Outcome

__all__ = ["markdown", "to_json", "outcome_from_dict", "write_report"]


def _cell(limit: Limit | None) -> str:
    if limit is None:
        return "-"
    bound = "" if limit.bound is None else f" ({'>=' if limit.lower else '<='} {limit.bound:.3g})"
    return f"{limit.measured:.3g}{bound}"


def markdown(outcomes) -> str:
    """The matrix as Markdown: the table, then each case's scales, checks and reason."""
    lines = ["| case | max overlap | largest speed | energy | steps | wall s | verdict |",
             "|---|---|---|---|---:|---:|---|"]
    for o in outcomes:
        lines.append(f"| {o.case} | {_cell(o.overlap)} | {_cell(o.speed)} | {_cell(o.energy)} | {o.steps} | "
                     f"{o.wall_seconds:.1f} | {o.verdict} |")
    lines.append("")
    for o in outcomes:
        lines.append(f"* **{o.case}**: {o.what}.")
        for name, limit in o.limits().items():
            scale = f" / {limit.scale}" if limit.scale else ""
            lines.append(f"  {name}{scale} = {limit.measured:.3g}"
                         + ("" if limit.bound is None else f", bound {limit.bound:.3g}")
                         + (f": {limit.derivation}" if limit.derivation else ""))
        if o.reason:
            lines.append(f"  {o.verdict}: {o.reason}")
    stable = sum(o.verdict == "stable" for o in outcomes)
    refused = sum(o.verdict == "refused" for o in outcomes)
    lines.append("")
    lines.append(f"{len(outcomes)} cases: {stable} stable within their bounds, {refused} refused up front, "
                 f"{len(outcomes) - stable - refused} neither")
    return "\n".join(lines) + "\n"


def to_json(outcomes, settings: dict | None = None) -> str:
    return json.dumps(clean_json({"settings": settings or {}, "cases": [o.to_dict() for o in outcomes]}), indent=2)


def outcome_from_dict(d: dict) -> Outcome:
    """An :class:`Outcome` back from :meth:`Outcome.to_dict` (a worker's JSON)."""
    d = dict(d)
    for key in ("overlap", "speed", "energy"):
        if d.get(key) is not None:
            d[key] = Limit(**d[key])
    d["checks"] = {k: Limit(**v) for k, v in (d.get("checks") or {}).items()}
    return Outcome(**d)


def write_report(outcomes, out: Path, settings: dict | None = None) -> dict:
    """``stability.md`` and ``stability.json`` under ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"markdown": out / "stability.md", "json": out / "stability.json"}
    atomic_text(paths["markdown"], markdown(outcomes))
    atomic_text(paths["json"], to_json(outcomes, settings) + "\n")
    return paths
