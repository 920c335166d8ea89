"""From a scene to a running engine: build, settle, cache.

A settled bed is expensive and reusable: it is cached on disk under a key
that hashes exactly the parameters that shape it
(:func:`bladeseg.build.settle_cache_key`, the blade's height included since
the blade stands in the bed while it settles), together with the engine state
(tangential history included), and shared by all runs that differ only in
what happens after settling. The cache lives in ``$BLADESEG_CACHE`` or
``~/.cache/bladeseg``.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bladeseg import kinds as K
from bladeseg import config as S
from bladeseg.build.engine_inputs import engine_inputs
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays


def cache_dir() -> Path:
    root = os.environ.get("BLADESEG_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "bladeseg")
    return Path(root) / "beds"


def make_engine(scene: S.Scene, particles: ParticleArrays | None = None, state: dict | None = None,
                blade_moving: bool = False) -> Engine:
    """An engine for the scene; with ``state`` it continues exactly from it."""
    particles = particles if particles is not None else S.build_particles(scene)
    inputs = engine_inputs(scene)
    return Engine(particles, S.build_box(scene), inputs.contact, state=state,
                  **inputs.engine_kwargs(blade_moving))


@dataclass
class SettleReport:
    time: float
    steps: int
    kinetic_energy_per_particle: float
    max_overlap: float
    criterion: str
    wall_seconds: float
    cached: bool = False
    history: list = field(default_factory=list)

    def to_dict(self):
        return {k: v for k, v in self.__dict__.items() if k != "history"} | {"history": self.history}


def settle(scene: S.Scene, engine: Engine, progress=None, check_every: float = 0.01) -> SettleReport:
    """Run with the blade at rest until it is time to start it (spec section 1):
    at ``blade_start_time``, or (``start = "rest"``) once the mean kinetic energy
    per bed particle is below the scene's threshold, at ``max_settle_time`` at
    the latest."""
    prep = scene.preparation
    t0 = time.perf_counter()
    n_bed = int(np.count_nonzero(engine.particles().kind < K.FIRST_KINEMATIC))
    threshold = scene.rest_kinetic_energy_joules
    end = prep.blade_start_time if prep.start == "time" else prep.max_settle_time
    chunk = max(1, int(round(check_every / engine.dt)))
    history = []
    criterion = "time"
    while engine.time < end - 0.5 * engine.dt:
        n = min(chunk, int(round((end - engine.time) / engine.dt)))
        engine.step(max(n, 1))
        ke = engine.kinetic_energy() / n_bed
        history.append((engine.time, ke))
        if progress:
            progress(engine.time, end, ke)
        if prep.start == "rest" and engine.time >= scene.rest_check_after and ke < threshold:
            criterion = "rest"
            break
    if prep.start == "rest" and criterion != "rest":
        criterion = "max_settle_time"
    return SettleReport(engine.time, engine.step_count, engine.kinetic_energy() / n_bed,
                        engine.max_overlap(), criterion, time.perf_counter() - t0, history=history)


def settled_engine(scene: S.Scene, use_cache: bool = True, progress=None, log=print):
    """(engine at blade start with the blade moving, SettleReport)."""
    key = S.settle_cache_key(scene)
    path = cache_dir() / f"{key}.npz"
    particles = S.build_particles(scene)
    if use_cache and path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                state = {k: z[k] for k in z.files if k != "report"}
                report = SettleReport(**json.loads(str(z["report"])))
            engine = make_engine(scene, particles, state=state)
            report.cached = True
            if log:
                log(f"settled bed from cache ({path.name[:12]}..., t = {report.time:.3f} s)")
            engine.set_blade_velocity((0.0, 0.0, scene.blade.speed))
            return engine, report
        except (OSError, ValueError, KeyError) as err:
            if log:
                log(f"ignoring unreadable cached bed {path.name}: {err}")
    engine = make_engine(scene, particles)
    report = settle(scene, engine, progress=progress)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        d = dict(engine.state_dict())
        d["report"] = np.array(json.dumps({k: v for k, v in report.__dict__.items()
                                           if k not in ("cached", "history")} | {"history": []}))
        np.savez(tmp, **d)
        os.replace(tmp, path)
    engine.set_blade_velocity((0.0, 0.0, scene.blade.speed))
    return engine, report
