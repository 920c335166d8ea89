"""What sleeping saves, paired: ``bladeseg study sleep``.

From one settled bed, two engines run the same blade passes side by side in
one process, one without the sleep effect and one with it; they advance in
alternating chunks (the order swapped every chunk), so the machine's load
falls on both alike. Reported per pass: wall time of each, their ratio
(the median of the per-chunk ratios, with its range), the awake fraction of
the sleeping one (mean, smallest), and each one's ``Y_CM`` at the pass end
(outside the blade window), largest overlap and sleepers touching the blade,
and the median speed of the far field (outside the wake zone) without
sleeping, which is what the calm threshold is up against.

The two trajectories diverge (DEM is chaotic), so a ``Y_CM`` difference in
one pass is not an error by itself: compare it with the seed-to-seed noise
of the accuracy study (``bladeseg study accuracy --knobs sleep``).
"""
from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path
from typing import Optional

import numpy as np

from bladeseg import config as S
from bladeseg import kinds as K
from bladeseg.sim.measure import blade_z_of, measure_record
from bladeseg.sim.settle import make_engine, settled_engine
from bladeseg.space import relative_to

__all__ = ["sleep_cost", "COLUMNS", "markdown"]

COLUMNS = ("pass", "chunks", "wall_off", "wall_on", "speedup_median", "speedup_min", "speedup_max", "awake_mean",
           "awake_min", "ycm_off", "ycm_on", "max_overlap_off_over_dS", "max_overlap_on_over_dS",
           "sleepers_touching_blade", "far_field_median_speed", "sleep_speed")


def far_field_speed(engine, scene) -> float:
    """Median speed [m/s] of the free particles outside the wake zone of ``scene``'s
    ``[sleep]`` table: what the calm threshold is up against."""
    p = engine.particles()
    free = p.kind < K.FIRST_KINEMATIC
    dz = relative_to(p.position[free, 2], blade_z_of(p, scene.L_z), scene.L_z)
    outside = (dz < -scene.sleep.wake_behind * scene.h) | (dz > scene.sleep.wake_ahead * scene.h)
    speed = np.linalg.norm(p.velocity[free][outside], axis=1)
    return float(np.median(speed)) if speed.size else math.nan


def sleep_cost(scene: S.Scene, passes: int = 1, chunks_per_pass: int = 20, log=print,
               max_chunks: Optional[int] = None) -> dict:
    """Run ``passes`` passes of ``scene`` with and without sleeping (the scene's
    ``[sleep]`` table), alternating chunks; returns ``{"rows": [...], "summary": {...}}``.
    ``max_chunks``: stop after this many chunks in all (the last row then
    covers part of a pass: its ``chunks`` says how much)."""
    if passes < 1 or chunks_per_pass < 1 or (max_chunks is not None and max_chunks < 1):
        raise ValueError("passes, chunks_per_pass and max_chunks must be >= 1")
    off_scene = scene.with_overrides({"effects.sleep": False})
    on_scene = scene.with_overrides({"effects.sleep": True})
    settled, _ = settled_engine(off_scene, log=log)
    state = settled.state_dict()
    start = settled.step_count
    settled.close()
    engines = {"off": make_engine(off_scene, state=state, blade_moving=True),
               "on": make_engine(on_scene, state=state, blade_moving=True)}
    for e in engines.values():  # compile before timing
        e.step(1)
    steps_per_pass = int(round(scene.L_z / (scene.blade.speed * scene.dt)))
    rows, ratios_all = [], []
    t_start = time.perf_counter()
    for n in range(1, passes + 1):
        wall = {"off": 0.0, "on": 0.0}
        ratios, awake, far = [], [], []
        end = start + n * steps_per_pass
        for c in range(chunks_per_pass):
            if max_chunks is not None and len(ratios_all) + len(ratios) >= max_chunks:
                break
            target = start + (n - 1) * steps_per_pass + (c + 1) * steps_per_pass // chunks_per_pass
            if c == chunks_per_pass - 1:
                target = end
            chunk = {}
            for name in (("off", "on") if c % 2 == 0 else ("on", "off")):
                e = engines[name]
                t0 = time.perf_counter()
                e.step(target - e.step_count)
                chunk[name] = time.perf_counter() - t0
                wall[name] += chunk[name]
            ratios.append(chunk["off"] / chunk["on"] if chunk["on"] > 0 else math.nan)
            awake.append(engines["on"].awake_count() / engines["on"].n_free)
            far.append(far_field_speed(engines["off"], on_scene))
            if log:
                log(f"  pass {n} chunk {c + 1}/{chunks_per_pass}: {chunk['off']:.2f} s awake, {chunk['on']:.2f} s "
                    f"sleeping (x{ratios[-1]:.2f}), awake fraction {awake[-1]:.3f}; without sleeping, the far "
                    f"field's median speed {far[-1]:.3g} m/s")
        rec = {k: measure_record(scene, e, n, start, wall[k], steps_per_pass).row for k, e in engines.items()}
        row = {"pass": n, "chunks": len(ratios), "wall_off": wall["off"], "wall_on": wall["on"],
               "speedup_median": statistics.median(ratios), "speedup_min": min(ratios),
               "speedup_max": max(ratios), "awake_mean": sum(awake) / len(awake), "awake_min": min(awake),
               "ycm_off": rec["off"]["segregation_index"], "ycm_on": rec["on"]["segregation_index"],
               "max_overlap_off_over_dS": rec["off"]["max_overlap_over_d_small"],
               "max_overlap_on_over_dS": rec["on"]["max_overlap_over_d_small"],
               "sleepers_touching_blade": engines["on"].sleepers_touching_blade(),
               "far_field_median_speed": statistics.median(far), "sleep_speed": engines["on"].sleep.speed}
        rows.append(row)
        ratios_all += ratios
        if len(ratios) < chunks_per_pass:
            break
        if log:
            log(f"pass {n}: {row['wall_off']:.1f} s awake, {row['wall_on']:.1f} s sleeping "
                f"(x{row['speedup_median']:.2f}, chunks {row['speedup_min']:.2f}-{row['speedup_max']:.2f}); "
                f"awake {row['awake_mean']:.3f} (min {row['awake_min']:.3f}); Y_CM {row['ycm_off']:.4f} / "
                f"{row['ycm_on']:.4f}")
    sleep = on_scene.sleep
    summary = {"scene": scene.name, "passes": passes, "chunks_per_pass": chunks_per_pass, "max_chunks": max_chunks,
               "particles": engines["on"].n, "free": engines["on"].n_free, "steps_per_pass": steps_per_pass,
               "sleep": {k: getattr(sleep, k) for k in ("speed", "calm_time", "force_change", "wake_ahead",
                                                        "wake_behind")},
               "speedup_median": statistics.median(ratios_all), "speedup_min": min(ratios_all),
               "speedup_max": max(ratios_all), "wall_seconds": time.perf_counter() - t_start}
    for e in engines.values():
        e.close()
    return {"rows": rows, "summary": summary}


def markdown(result: dict) -> str:
    s = result["summary"]
    sl = ", ".join(f"{k} {v:g}" for k, v in s["sleep"].items())
    lines = [f"Scene `{s['scene']}` ({s['particles']} spheres, {s['free']} free), sleep: {sl}; "
             f"{s['passes']} passes in {s['chunks_per_pass']} alternating chunks each"
             + (f", stopped after {s['max_chunks']} chunks" if s.get("max_chunks") else "") + ".", "",
             "| pass (chunks) | wall awake [s] | wall sleeping [s] | speed-up (median, range) | awake fraction (mean, min) "
             "| Y_CM awake | Y_CM sleeping | max overlap / d_S (awake, sleeping) | sleepers on the blade "
             "| far-field median speed awake [m/s] (sleep.speed) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['pass']} ({r['chunks']}) | {r['wall_off']:.1f} | {r['wall_on']:.1f} | {r['speedup_median']:.2f} "
                     f"({r['speedup_min']:.2f}-{r['speedup_max']:.2f}) | {r['awake_mean']:.3f}, {r['awake_min']:.3f} "
                     f"| {r['ycm_off']:.4f} | {r['ycm_on']:.4f} | {r['max_overlap_off_over_dS']:.3f}, "
                     f"{r['max_overlap_on_over_dS']:.3f} | {r['sleepers_touching_blade']} "
                     f"| {r['far_field_median_speed']:.3g} ({r['sleep_speed']:.3g}) |")
    lines.append("")
    lines.append(f"All chunks: speed-up {s['speedup_median']:.2f} (median; range {s['speedup_min']:.2f}-"
                 f"{s['speedup_max']:.2f}); {s['wall_seconds']:.0f} s in all.")
    return "\n".join(lines) + "\n"


def write(result: dict, out: Optional[Path]) -> list:
    if out is None:
        return []
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sleep.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "sleep.md").write_text(markdown(result))
    return [out / "sleep.json", out / "sleep.md"]
