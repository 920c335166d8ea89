"""The periodic box: the blade's prescribed motion across z = L_z, and a
frictional contact whose pair crosses z = L_z and changes owner meanwhile.
"""
from __future__ import annotations

import numpy as np

from bladeseg import kinds as K
from bladeseg.contact import ContactModel
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box
from bladeseg.studies.validate_core import Check, flag, pair_owner, round_off


def blade_kinematics(steps=300, speed=0.1):
    """Blade spheres move exactly v_b dt per step (position from the step count)
    and re-enter at z = 0 after leaving at z = L_z."""
    L = 0.05
    dt = 1e-5
    z0 = L - speed * dt * steps / 2  # wraps half-way through
    pos = [[0.01, 0.01, z0], [0.03, 0.03, 0.02]]
    p = ParticleArrays(pos, [1.1e-3, 2e-3], [K.BLADE, K.SMALL])
    e = Engine(p, Box(L, 0.05, L), ContactModel(), dt=dt, blade_velocity=(0, 0, speed),
               effects=Effects(gravity=False))
    worst = 0.0
    wrapped = False
    for k in range(1, steps + 1):
        e.step()
        z = e.positions()[0, 2]
        expect = (z0 + speed * k * dt) % L
        worst = max(worst, abs(z - expect))
        wrapped |= z < z0 - L / 2
    e.close()
    return [Check("blade kinematics", "max |z - (z0 + v_b n dt) mod L_z| [m]", 0.0, worst, 1e-15, absolute=True),
            Check("blade kinematics", "re-entered at z = 0", 1.0, float(wrapped), 0.0)]


def _drifting_collision(shift, contact_time, drift, closing, sideways, L=0.05, r=2e-3):
    """Two free spheres (tags 0 behind, 1 ahead) drifting at ``drift`` along +z
    collide head-on along z with a sideways slip along x; the run rebuilds the
    neighbour rows every step (re-sorting by cell), so the pair's owner is
    re-decided every step. With ``shift`` = 0 sphere 1's centre crosses
    z = L_z half-way through the contact. Returns per-step history beta_01,
    z of both spheres, overlap and the pair's owner."""
    dt = contact_time / 50
    gap = (10 + 0.37) * 2 * closing * dt  # contact begins 10.37 steps in
    z1 = L - drift * (10 * dt + contact_time / 2) + shift
    z0 = z1 - 2 * r - gap
    x = L * 0.54  # inside one x cell, far from its faces: only z decides the owner
    p = ParticleArrays([[x, 0.025, z0 % L], [x, 0.025, z1 % L]], [r, r], [K.SMALL, K.SMALL],
                       [[sideways / 2, 0, drift + closing], [-sideways / 2, 0, drift - closing]])
    e = Engine(p, Box(L, 0.05, L), ContactModel(contact_time, 0.8, 0.4), dt=dt,
               effects=Effects(gravity=False, kinematic=False), skin=1e-4)
    hist, z, overlap, owner = [], [], [], []
    for _ in range(int(1.5 * contact_time / dt) + 20):
        e.step()
        e.rebuild()
        hist.append(e.contact_history().get((0, 1), np.zeros(3)))
        pos = e.positions()
        z.append(pos[:, 2].copy())
        overlap.append(2 * r - np.linalg.norm(e.box.minimum_image(pos[0] - pos[1])))
        owner.append(pair_owner(e, 0, 1))
    e.close()
    return np.array(hist), np.array(z), np.array(overlap), owner


def periodic_history(contact_time=2e-3, drift=1.0, closing=0.05, sideways=0.1):
    """A frictional collision whose pair crosses z = L_z keeps its tangential
    history, continuous through the owner change that the crossing forces.

    Rows are half lists owned by the particle first in cell order (lowest z
    cell here). Sphere 1, ahead, starts as the partner; when its centre wraps
    from near L_z to near 0 it comes first in cell order, so the next rebuild
    moves the pair to sphere 1's row and carry_history stores the history
    there with its sign flipped (beta_10 = -beta_01). The reference is the same
    collision 2 cm further from the boundary, where no wrap happens and the
    owner stays sphere 0: beta_01 must follow it to round-off (positions
    differ by the shift, so the last bits do)."""
    crossing, z, overlap, owner = _drifting_collision(0.0, contact_time, drift, closing, sideways)
    inside, z_in, overlap_in, owner_in = _drifting_collision(-0.02, contact_time, drift, closing, sideways)
    L = 0.05
    touching = overlap > 0
    near_top, near_zero = z[:-1, 1] > L - 0.005, z[1:, 1] < 0.005
    wrapped = bool(np.any(near_top & near_zero & touching[:-1] & touching[1:]))
    owners_touching = {o for o, c in zip(owner, touching) if c}
    scale = np.abs(inside).max()
    diff = float(np.abs(crossing - inside).max() / scale)
    tol = 1e-6 if round_off() < 1e-9 else 1e-4
    name = "pair crossing z = L_z in contact"
    return [Check(name, "history difference / |history|", 0.0, diff, tol, absolute=True),
            flag(name, "sphere 1 wrapped from near L_z to near 0 while touching", wrapped),
            flag(name, "owner changed from 0 to 1 while touching", owners_touching == {0, 1}),
            flag(name, "reference: owner stayed 0 throughout", {o for o, c in zip(owner_in, overlap_in > 0) if c} == {0}),
            # the history of step k+1 comes from the positions after step k
            flag(name, "history present throughout the contact",
                 bool(np.all(np.linalg.norm(crossing[1:][touching[:-1]], axis=1) > 0)))]
