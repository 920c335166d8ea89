"""The accuracy study's report: :class:`StudyResult`, the markdown table, and
the files (accuracy.csv, accuracy.json, accuracy.md, accuracy.png)."""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from bladeseg.io.jsonsafe import clean_json
from bladeseg.studies.comparison import CSV_COLUMNS, WITHIN_NOISE_FACTOR
from bladeseg.studies.knobs import label_value
from bladeseg.studies.plot import plot_accuracy

__all__ = ["StudyResult", "markdown_table", "write_outputs"]


@dataclass
class StudyResult:
    """The study's runs, the reference statistics, its settings and its files."""
    rows: list            # one dict per run (CSV_COLUMNS and more), reference seeds first
    reference: dict       # per statistic: mean, std, floor; and the mean profile
    settings: dict
    out_dir: Path
    total_wall_seconds: float
    paths: dict


def _fmt(v, digits=4):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def markdown_table(result: StudyResult) -> str:
    """The study as a markdown table: cost, statistics and their errors
    (``~``: within noise), analytic errors; then the reference's spread."""
    ref = result.reference
    head = ["run", "s/pass", "s/sim-s", "Mpart-steps/s", "rise/pass", "err", "Y_CM last", "err",
            "c_L(y) RMS", "phi", "err", "depth mm", "err mm", "max ov/d_S", "err", "e err", "t_c err",
            "wall e err", "wall t_c err"]
    sleeping = any(r.get("awake_fraction", 1.0) < 1.0 for r in result.rows)
    if sleeping:
        head.append("awake")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def err(r, name, scale=1.0):
        v = r.get(f"{name}_error" if name != "profile_rms" else name)
        mark = "~" if r.get(f"{name}_within_noise") else ""
        return _fmt(v * scale if v is not None else v, 2) + mark

    for r in result.rows:
        cells = [r["label"], _fmt(r["wall_per_pass"], 3), _fmt(r["wall_per_simulated_second"], 3),
                 _fmt(r["particle_steps_per_second"] / 1e6, 3),
                 _fmt(r["ycm_rise_per_pass"]), err(r, "ycm_rise_per_pass"),
                 _fmt(r["ycm_last"]), err(r, "ycm_last"), err(r, "profile_rms"),
                 _fmt(r["packing_fraction"]), err(r, "packing_fraction"),
                 _fmt(r["settled_depth"] * 1e3), err(r, "settled_depth", 1e3),
                 _fmt(r["max_overlap_over_d_small"], 3), err(r, "max_overlap_over_d_small"),
                 _fmt(r["impact_restitution_error"], 2), _fmt(r["impact_duration_error"], 2),
                 _fmt(r["wall_impact_restitution_error"], 2), _fmt(r["wall_impact_duration_error"], 2)]
        if sleeping:
            cells.append(_fmt(r.get("awake_fraction", 1.0), 3))
        lines.append("| " + " | ".join(cells) + " |")
    floor = ["noise floor", "", "", "", "", _fmt(ref["ycm_rise_per_pass"]["floor"], 2), "",
             _fmt(ref["ycm_last"]["floor"], 2), _fmt(ref["profile_rms"]["floor"], 2), "",
             _fmt(ref["packing_fraction"]["floor"], 2), "", _fmt(ref["settled_depth"]["floor"] * 1e3, 2), "",
             _fmt(ref["max_overlap_over_d_small"]["floor"], 2), "", "", "", ""] + ([""] if sleeping else [])
    lines.append("| " + " | ".join(floor) + " |")
    s = result.settings
    knobs = "; ".join(f"{k} = {', '.join(label_value(x) for x in v)}" for k, v in s["knobs"].items())
    lines += ["", f"Base scene {s['base']}, {s['passes']} passes, reference with {s['seeds']} seeds; "
              f"knobs (reference first): {knobs}.",
              f"err = |value - reference mean|; ~ = within {WITHIN_NOISE_FACTOR:g}x the noise floor "
              f"(reference seed spread x sqrt(1 + 1/seeds)). e err, t_c err: analytic relative errors "
              f"of restitution and contact duration (bed-bed; wall: bed onto a wall sphere). "
              f"Wall time per pass excludes settling and, with 2+ passes, the first pass."
              + (" awake: mean fraction of the bed awake (the sleep effect)." if sleeping else "")]
    return "\n".join(lines)


def write_outputs(result: StudyResult) -> dict:
    """accuracy.csv, accuracy.json, accuracy.md, accuracy.png in ``result.out_dir``."""
    out = Path(result.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / "accuracy.csv", "json": out / "accuracy.json", "md": out / "accuracy.md",
             "png": out / "accuracy.png"}
    with open(paths["csv"], "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in result.rows:
            w.writerow(["" if r.get(c) is None or (isinstance(r.get(c), float) and not math.isfinite(r[c]))
                        else r.get(c) for c in CSV_COLUMNS])
    doc = {"settings": result.settings, "reference": result.reference, "rows": result.rows,
           "total_wall_seconds": result.total_wall_seconds, "columns": list(CSV_COLUMNS)}
    paths["json"].write_text(json.dumps(clean_json(doc), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    paths["md"].write_text(markdown_table(result) + "\n", encoding="utf-8")
    plot_accuracy(result, paths["png"])
    return paths
