"""The numbers a run's flow recorders measured, from its ``flow/`` files.

``python -m bladeseg.studies.flow_summary RUN_DIR [--json]`` reads the files
through :mod:`bladeseg.io.flow` and prints, for what is there:

* **mean speed**: ``|v|/v_b`` near the blade per pass, its first pass, the
  range of the others and the median over all recorded passes;
* **velocity field**: the largest and smallest ``v_z/v_b`` of a cell and where
  (height above the wall top, distance from the blade), and the mean
  ``|<v>|/v_b`` (count-weighted over cells) of the cells behind and ahead of
  the mean-speed window (when ``mean_speed.csv`` gives it);
* **bump**: ``bump_height/h_b`` at N = 0 and, over the passes N >= 1, its
  mean +- standard deviation (ddof = 1), range and mean position ``z_rel/h``;
* **displacement**: per band and species the mean of ``mean_dy_over_hb``
  over the passes weighted by their tracers, the tracers per pass, and large
  minus small per band;
* **trajectories**: per recorded pass, band and species the mean net
  ``dz/h_b`` and ``dy/h_b`` of the tracers over the pass;
* **layer**: per recorded pass the mean thickness, the dominant wavelength
  (and ``L_z/wavelength``) and its amplitude.

Every number docs/flow.md quotes about a run's flow is printed here.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from bladeseg.io import flow as F

__all__ = ["summarize", "format_summary", "main"]

SPECIES = ("small", "large")


def _f(x) -> float:
    return float(x) if x is not None and math.isfinite(float(x)) else math.nan


def mean_speed_summary(ms: dict) -> dict:
    passes, speed = ms["pass"], ms["mean_speed_over_vb"]
    later = speed[1:] if len(speed) > 1 else speed[:0]
    return {"passes": passes.tolist(), "mean_speed_over_vb": speed.tolist(),
            "first": {"pass": int(passes[0]), "value": _f(speed[0])} if len(speed) else None,
            "others_min": _f(later.min()) if later.size else math.nan,
            "others_max": _f(later.max()) if later.size else math.nan,
            "median": _f(np.median(speed)) if len(speed) else math.nan,
            "z_rel_min": _f(ms["z_rel_min"][0]) if len(speed) else math.nan,
            "z_rel_max": _f(ms["z_rel_max"][0]) if len(speed) else math.nan}


def velocity_field_summary(v: dict, window=None) -> dict:
    v_b, z_rel, y = float(v["v_b"]), v["z_rel"], v["y"]
    vz = v["v_z"] / v_b
    out = {"passes": np.asarray(v["passes"]).tolist(), "windows": int(v["windows"])}
    if not np.isfinite(vz).any():
        return out
    for name, pick in (("max", np.nanargmax), ("min", np.nanargmin)):
        i, j = np.unravel_index(pick(vz), vz.shape)
        out[f"v_z_{name}_over_vb"] = _f(vz[i, j])
        out[f"v_z_{name}_at"] = {"y": _f(y[i]), "z_rel": _f(z_rel[j])}
    if window is not None and math.isfinite(window[0]):
        speed = np.sqrt(v["v_x"] ** 2 + v["v_y"] ** 2 + v["v_z"] ** 2) / v_b
        count = np.where(np.isfinite(speed), v["count"], 0)
        for side, cols in (("behind", z_rel < window[0]), ("ahead", z_rel > window[1])):
            c = count[:, cols]
            out[f"speed_{side}_window_over_vb"] = (_f(np.nansum(speed[:, cols] * c) / c.sum()) if c.sum() > 0
                                                   else math.nan)
        out["window"] = [float(window[0]), float(window[1])]
    return out


def bump_summary(b: dict) -> dict:
    h_b, h = float(b["h_b"]), float(b["h"])
    passes, height, where = b["passes"], b["bump_height"] / h_b, b["bump_z_rel"] / h
    later = passes >= 1
    out = {"passes": passes.tolist(), "bump_height_over_hb": height.tolist(), "bump_z_rel_over_h": where.tolist(),
           "at_zero": _f(height[passes == 0][0]) if (passes == 0).any() else math.nan}
    if later.any():
        hl = height[later]
        out.update(mean=_f(hl.mean()), std=_f(hl.std(ddof=1)) if hl.size > 1 else math.nan, min=_f(hl.min()),
                   max=_f(hl.max()), mean_z_rel_over_h=_f(where[later].mean()),
                   first_pass=int(passes[later][0]), last_pass=int(passes[later][-1]))
    return out


def displacement_summary(d: dict) -> list:
    rows = []
    for band in sorted(set(d["band"].tolist())):
        entry = {"band": band}
        for s, name in enumerate(SPECIES):
            sel = (d["band"] == band) & (d["species"] == s)
            n = d["n_tracers"][sel]
            m = d["mean_dy_over_hb"][sel]
            ok = (n > 0) & np.isfinite(m)
            entry["band_lo"], entry["band_hi"] = _f(d["band_lo"][sel][0]), _f(d["band_hi"][sel][0])
            entry[name] = {"mean_dy_over_hb": _f(np.sum(m[ok] * n[ok]) / n[ok].sum()) if ok.any() else math.nan,
                           "tracers_min": int(n.min()), "tracers_max": int(n.max()),
                           "tracers_mean": _f(n.mean()), "passes": int(sel.sum())}
        entry["large_minus_small"] = entry["large"]["mean_dy_over_hb"] - entry["small"]["mean_dy_over_hb"]
        rows.append(entry)
    return rows


def trajectory_summary(tracks: dict) -> list:
    out = []
    for n, tr in tracks.items():
        h_b = float(tr["h_b"])
        dz = (tr["z"][-1] - tr["z0"]) / h_b if tr["z"].shape[0] else np.zeros(0)
        dy = (tr["y"][-1] - tr["y0"]) / h_b if tr["y"].shape[0] else np.zeros(0)
        for band in range(len(tr["bands"])):
            for s, name in enumerate(SPECIES):
                sel = (tr["band"] == band) & (tr["species"] == s)
                k = int(sel.sum())
                out.append({"pass": int(n), "band": band, "band_lo": _f(tr["bands"][band][0]),
                            "band_hi": _f(tr["bands"][band][1]), "species": name, "tracers": k,
                            "mean_dz_over_hb": _f(dz[sel].mean()) if k else math.nan,
                            "mean_dy_over_hb": _f(dy[sel].mean()) if k else math.nan})
    return out


def layer_summary(lay: dict) -> list:
    L_z = float(lay["L_z"])
    return [{"pass": int(n), "mean_thickness": _f(t), "wavelength": _f(w),
             "L_z_over_wavelength": _f(L_z / w) if math.isfinite(w) and w > 0 else math.nan, "amplitude": _f(a)}
            for n, t, w, a in zip(lay["passes"], lay["mean_thickness"], lay["wavelength"], lay["amplitude"])]


def summarize(run_dir) -> dict:
    """Every flow summary of ``run_dir`` whose file is present (None for the others)."""
    ms, v = F.read_mean_speed(run_dir), F.read_velocity_field(run_dir)
    b, d = F.read_bump(run_dir), F.read_displacement(run_dir)
    tracks, lay = F.read_trajectories(run_dir), F.read_layer(run_dir)
    speed = mean_speed_summary(ms) if ms is not None and len(ms["pass"]) else None
    window = (speed["z_rel_min"], speed["z_rel_max"]) if speed else None
    some = next((x for x in (v, b, lay) if x is not None), None)
    scalars = {k: float(some[k]) for k in F.SCALARS} if some is not None else None
    return {"run_dir": str(run_dir), "scalars": scalars, "mean_speed": speed,
            "velocity_field": velocity_field_summary(v, window) if v is not None else None,
            "bump": bump_summary(b) if b is not None and len(b["passes"]) else None,
            "displacement": displacement_summary(d) if d is not None and len(d["pass"]) else None,
            "trajectories": trajectory_summary(tracks) if tracks else None,
            "layer": layer_summary(lay) if lay is not None and len(lay["passes"]) else None}


def _mm(x) -> str:
    return "nan" if not math.isfinite(x) else f"{x * 1e3:.1f} mm"


def _bands(lo, hi) -> str:
    return f"{lo:.3f}-{hi:.3f} h"


def format_summary(s: dict) -> str:
    lines = [f"flow of {s['run_dir']}"]
    sc = s["scalars"]
    if sc:
        lines.append(f"h = {_mm(sc['h'])}, h_b = {_mm(sc['h_b'])}, v_b = {sc['v_b']:g} m/s, L_z = {_mm(sc['L_z'])} "
                     f"= {sc['L_z'] / sc['h']:.2f} h")
    h = sc["h"] if sc else math.nan
    ms = s["mean_speed"]
    if ms:
        lines += ["", f"mean speed |v|/v_b within z_rel {ms['z_rel_min'] / h:+.2f} h to {ms['z_rel_max'] / h:+.2f} h:",
                  "  per pass: " + " ".join(f"{n}:{x:.3f}" for n, x in zip(ms["passes"], ms["mean_speed_over_vb"])),
                  f"  pass {ms['first']['pass']}: {ms['first']['value']:.3f}; later passes {ms['others_min']:.3f} to "
                  f"{ms['others_max']:.3f}; median over passes {ms['passes'][0]}-{ms['passes'][-1]}: "
                  f"{ms['median']:.3f}"]
    v = s["velocity_field"]
    if v:
        lines += ["", f"velocity field (passes {','.join(str(n) for n in v['passes'])}, {v['windows']} windows):"]
        for name in ("max", "min"):
            if f"v_z_{name}_over_vb" in v:
                at = v[f"v_z_{name}_at"]
                lines.append(f"  {name} v_z = {v[f'v_z_{name}_over_vb']:+.3f} v_b at y = {_mm(at['y'])} above the "
                             f"wall top, z_rel = {_mm(at['z_rel'])}")
        if "window" in v:
            lines.append(f"  count-weighted mean |<v>|/v_b behind the mean-speed window (z_rel < "
                         f"{v['window'][0] / h:+.2f} h): {v['speed_behind_window_over_vb']:.3f}; ahead of it "
                         f"(z_rel > {v['window'][1] / h:+.2f} h): {v['speed_ahead_window_over_vb']:.3f}")
    b = s["bump"]
    if b:
        lines += ["", "bump:", f"  bump_height/h_b at N = 0: {b['at_zero']:.3f}"]
        if "mean" in b:
            lines.append(f"  over passes {b['first_pass']}-{b['last_pass']}: mean {b['mean']:.3f} +- {b['std']:.3f} "
                         f"(std), range {b['min']:.3f} to {b['max']:.3f}; top at z_rel = "
                         f"{b['mean_z_rel_over_h']:+.3f} h on average")
    d = s["displacement"]
    if d:
        lines += ["", "net vertical displacement per pass / h_b (mean over passes, weighted by tracers):"]
        for e in d:
            sm, lg = e["small"], e["large"]
            lines.append(f"  band {e['band']} ({_bands(e['band_lo'], e['band_hi'])}): small {sm['mean_dy_over_hb']:+.3f}"
                         f" ({sm['tracers_min']}-{sm['tracers_max']} tracers/pass, mean {sm['tracers_mean']:.1f}), "
                         f"large {lg['mean_dy_over_hb']:+.3f} ({lg['tracers_min']}-{lg['tracers_max']}, mean "
                         f"{lg['tracers_mean']:.1f}); large - small {e['large_minus_small']:+.3f}")
    t = s["trajectories"]
    if t:
        lines += ["", "trajectories, net move over the pass / h_b (mean over tracers):"]
        for e in t:
            lines.append(f"  pass {e['pass']} band {e['band']} ({_bands(e['band_lo'], e['band_hi'])}) {e['species']}: "
                         f"{e['tracers']} tracers, dz {e['mean_dz_over_hb']:+.2f}, dy {e['mean_dy_over_hb']:+.2f}")
    lay = s["layer"]
    if lay:
        lines += ["", "large-rich top layer:"]
        for e in lay:
            lines.append(f"  N = {e['pass']}: mean thickness {_mm(e['mean_thickness'])}, dominant wavelength "
                         f"{_mm(e['wavelength'])} (L_z/{e['L_z_over_wavelength']:.2f}), amplitude "
                         f"{_mm(e['amplitude'])}")
    if len(lines) <= 2:
        lines.append("no flow files (flow/ is empty or absent)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bladeseg.studies.flow_summary", description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON instead")
    args = ap.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        print(f"flow_summary: error: {run_dir} is not a directory", file=sys.stderr)
        return 2
    from bladeseg.errors import RunError
    try:
        s = summarize(run_dir)
    except RunError as err:
        print(f"flow_summary: error: {err}", file=sys.stderr)
        return 2
    if args.json:
        from bladeseg.io.jsonsafe import clean_json
        print(json.dumps(clean_json(s), indent=2))
    else:
        print(format_summary(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
