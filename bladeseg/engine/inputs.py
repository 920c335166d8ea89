"""The engine's own checks of what it is handed (a scene's checks come
first, in :mod:`bladeseg.config.checks`; these guard the engine used
directly from Python): one ValueError naming the particle or the value."""
from __future__ import annotations

import numpy as np

from bladeseg import kinds as K
from bladeseg.contact import MIN_STEPS_PER_CONTACT
from bladeseg.particles import ParticleArrays

__all__ = ["validate_inputs", "replica_sizes"]


def validate_inputs(engine, p: ParticleArrays, dt, skin):
    """Refuse particles, density, dt and skin the engine cannot run with."""
    if len(p) == 0:
        raise ValueError("no particles")
    if not np.all(np.isfinite(p.position)) or not np.all(np.isfinite(p.velocity)):
        bad = int(np.nonzero(~np.isfinite(p.position).all(1) | ~np.isfinite(p.velocity).all(1))[0][0])
        raise ValueError(f"particle {bad} has a non-finite position or velocity")
    if not np.all(p.radius > 0) or not np.all(np.isfinite(p.radius)):
        bad = int(np.nonzero(~(p.radius > 0) | ~np.isfinite(p.radius))[0][0])
        raise ValueError(f"particle {bad} has radius {p.radius[bad]!r}; radii must be positive")
    if not (engine.density > 0 and np.isfinite(engine.density)):
        raise ValueError(f"density must be positive, got {engine.density!r}")
    if np.any((p.kind < 0) | (p.kind >= K.N_KINDS)):
        raise ValueError(f"kind codes must be in 0..{K.N_KINDS - 1}")
    if p.is_kinematic.all():
        raise ValueError("every particle is kinematic: nothing to simulate")
    if p.is_kinematic.any() and not engine.effects.kinematic:
        raise ValueError("the particles include wall/blade spheres but the 'kinematic' effect is off")
    y = p.position[:, 1]
    if np.any((y < 0) | (y > engine.box.ly)):
        bad = int(np.nonzero((y < 0) | (y > engine.box.ly))[0][0])
        raise ValueError(f"particle {bad} starts at y = {y[bad]:.4g} m, outside 0..{engine.box.ly:.4g} m")
    tc = engine.contact.shortest_contact_time
    if dt is not None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"time step dt must be positive, got {dt!r}")
        if dt > tc / MIN_STEPS_PER_CONTACT:
            raise ValueError(
                f"time step dt = {dt:.3g} s is longer than t_c / 5 = {tc / 5:.3g} s: a contact would "
                f"last fewer than 5 steps and the spring-dashpot integration loses its accuracy "
                f"and stability; use dt <= t_c / 5 (t_c / 50 is the default)")
    if skin is not None and not (np.isfinite(skin) and skin > 0):
        raise ValueError(f"skin must be a positive length, got {skin!r}")


def replica_sizes(replicas, p: ParticleArrays, effects) -> list:
    """The engine's ``replicas`` argument checked: the particle count of each
    replica, in order, summing to ``len(p)`` (None: one replica of them all)."""
    if replicas is None:
        return [len(p)]
    try:
        sizes = [int(k) for k in replicas]
    except (TypeError, ValueError):
        raise ValueError(f"replicas must be a list of particle counts, got {replicas!r}") from None
    if not sizes or min(sizes) < 1 or sum(sizes) != len(p):
        raise ValueError(f"replicas {sizes[:8]}{'...' if len(sizes) > 8 else ''} must be positive particle "
                         f"counts that add up to the {len(p)} particles given (one block per replica)")
    if effects.sleep and len(sizes) > 1:
        raise ValueError("the sleep effect runs one system at a time (its wake zone follows one blade): "
                         "run replicas without sleep, or each sleeping scene alone")
    edges = np.concatenate([[0], np.cumsum(sizes)])
    for r, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        if p.is_kinematic[lo:hi].all():
            raise ValueError(f"replica {r} (particles {lo}..{hi - 1}) has no free particle: nothing to simulate")
    return sizes
