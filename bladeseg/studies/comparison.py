"""What the accuracy study compares: the statistics of a run, the CSV
columns, and each run's error against the reference seeds' mean with the
noise floor from their spread (see :mod:`bladeseg.studies.accuracy`)."""
from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["STATISTICS", "ANALYTIC", "COST", "CSV_COLUMNS", "WITHIN_NOISE_FACTOR", "compare_to_reference"]

# (name, label for table/plot, compared against the reference?)
STATISTICS: tuple[tuple[str, str], ...] = (
    ("ycm_rise_per_pass", "per-pass rise of Y_CM"),
    ("ycm_last", "Y_CM at the last pass"),
    ("profile_rms", "RMS of c_L(y) - reference mean"),
    ("packing_fraction", "settled packing fraction"),
    ("settled_depth", "settled depth [m]"),
    ("max_overlap_over_d_small", "max overlap / d_S"),
)
ANALYTIC = ("impact_restitution_error", "impact_duration_error",
            "wall_impact_restitution_error", "wall_impact_duration_error")
COST = ("wall_per_pass", "wall_per_simulated_second", "particle_steps_per_second", "n_particles",
        "steps_per_pass", "passes", "settle_wall_seconds", "settle_cached", "awake_fraction")
CSV_COLUMNS: tuple[str, ...] = (
    ("label", "role", "knob", "value", "seed") + COST + ("y0",)
    + tuple(n for n, _ in STATISTICS)
    + tuple(f"{n}_error" for n, _ in STATISTICS if n != "profile_rms")
    + tuple(f"{n}_within_noise" for n, _ in STATISTICS)
    + ANALYTIC + ("run_dir",))
WITHIN_NOISE_FACTOR = 2.0


def _profile_table(profiles):
    n = max(len(p) for p in profiles)
    a = np.full((len(profiles), n), np.nan)
    for i, p in enumerate(profiles):
        a[i, :len(p)] = p
    return a


def _profile_rms(p, ref_mean) -> float:
    n = min(len(p), len(ref_mean))
    d = np.asarray(p[:n], float) - np.asarray(ref_mean[:n], float)
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d * d))) if d.size else math.nan


def compare_to_reference(rows: list) -> dict:
    """The reference seeds' statistics (mean, std, noise floor; the mean
    profile) and each row's errors against them, with their within-noise
    verdicts (written into the rows)."""
    refs = [r for r in rows if r["role"] == "reference"]
    n = len(refs)
    prof = _profile_table([r["profile"] for r in refs])
    with np.errstate(all="ignore"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ref_profile = np.nanmean(prof, axis=0)
            var = np.nanvar(prof, axis=0, ddof=1) if n > 1 else np.full(prof.shape[1], np.nan)
    scale = math.sqrt(1.0 + 1.0 / n)
    good = np.isfinite(var)
    reference = {"seeds": n, "profile_mean": [None if not math.isfinite(v) else float(v) for v in ref_profile]}
    reference["profile_rms"] = {"mean": 0.0, "std": float(np.sqrt(np.mean(var[good]))) if good.any() else math.nan}
    reference["profile_rms"]["floor"] = reference["profile_rms"]["std"] * scale
    for name, _ in STATISTICS:
        if name == "profile_rms":
            continue
        vals = np.array([r[name] for r in refs], float)
        std = float(np.std(vals, ddof=1)) if n > 1 else math.nan
        reference[name] = {"mean": float(np.mean(vals)), "std": std, "floor": std * scale}
    for r in rows:
        r["profile_rms"] = _profile_rms(r["profile"], ref_profile)
        floor = reference["profile_rms"]["floor"]
        r["profile_rms_within_noise"] = bool(r["profile_rms"] <= WITHIN_NOISE_FACTOR * floor)
        for name, _ in STATISTICS:
            if name == "profile_rms":
                continue
            err = abs(r[name] - reference[name]["mean"])
            r[f"{name}_error"] = err
            r[f"{name}_within_noise"] = bool(err <= WITHIN_NOISE_FACTOR * reference[name]["floor"])
    return reference
