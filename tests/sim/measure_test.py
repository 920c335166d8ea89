"""What a record measures, on synthetic states without a simulation: the
settled-bed report leaves out the run's one blade window (the rule Y_CM uses),
not a second window of its own."""
from types import SimpleNamespace

import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg.particles import ParticleArrays
from bladeseg.sim.measure import settled_bed_report
from support import tiny_scene


def random_bed(sc, blade_z, n=3000, seed=1):
    """Small spheres uniform in the box up to the target depth, plus one blade sphere at ``blade_z``."""
    rng = np.random.default_rng(seed)
    r = 0.5 * sc.bed.d_small
    position = np.column_stack([rng.uniform(0, sc.L_x, n), sc.wall_top + rng.uniform(r, sc.h - r, n),
                                rng.uniform(0, sc.L_z, n)])
    position = np.vstack([position, [0.5 * sc.L_x, sc.wall_top + 0.5 * sc.h_b, blade_z]])
    kind = np.r_[np.full(n, K.SMALL), K.BLADE]
    return ParticleArrays(position, np.full(n + 1, r), kind, np.zeros_like(position))


@pytest.mark.parametrize("behind, ahead", [(0.5, 1.0), (1.0, 2.0)])
def test_settled_bed_report_leaves_out_the_run_blade_window(behind, ahead):
    """Depth and packing fraction equal those of the same bed with the
    particles whose centre lies in [blade_z - behind h, blade_z + ahead h]
    (periodic) removed by hand and the area reduced by the window's length.
    The tiny box is 5 h long, so the run's window (1.5 h or 3 h) differs from
    the standard fixed window (L_z/20 behind, L_z/10 ahead: 0.75 h) and a
    report using that one measures a different subset."""
    sc = tiny_scene(f"record.region_behind={behind}", f"record.region_ahead={ahead}")
    blade_z = 0.07  # the window wraps across z = 0
    p = random_bed(sc, blade_z)
    got = settled_bed_report(sc, SimpleNamespace(particles=lambda: p))
    rel = (p.position[:, 2] - blade_z + 0.5 * sc.L_z) % sc.L_z - 0.5 * sc.L_z
    outside = (rel < -behind * sc.h) | (rel > ahead * sc.h)
    length = (behind + ahead) * sc.h
    bed = A.measure_settled_bed(p.position[outside], p.radius[outside], p.kind[outside], sc.wall_top, sc.L_x,
                                sc.L_z - length)
    assert got["measured_depth"] == pytest.approx(bed.depth, rel=1e-12)
    assert got["packing_fraction"] == pytest.approx(bed.packing_fraction, rel=1e-12)
    assert got["target_depth"] == sc.h
