"""A poured bidisperse bed settles with the study's contact parameters
(t_c = 0.5 ms, epsilon = 0.8, mu = 0.4, dt = t_c/50): its kinetic energy
decays, overlaps stay below 1 % of the small diameter, and the bulk packing
fraction lands in the random-packing range 0.55-0.65."""
import numpy as np

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg.sim import settle as prepare
from bladeseg import config as S


def test_poured_bed_settles():
    sc = S.preset("tiny").with_overrides([
        "contact.contact_time=0.5e-3", "numerics.tc_over_dt=50", "bed.depth_over_dL=3",
        "effects.blade=false", "domain.width_over_dL=3", "domain.headroom=0.005"])
    e = prepare.make_engine(sc)
    p0 = e.particles()
    n_bed = int((p0.kind < K.FIRST_KINEMATIC).sum())
    ke = []
    for _ in range(30):
        e.step(int(0.02 / e.dt))
        ke.append(e.kinetic_energy() / n_bed)
    p = e.particles()
    peak = int(np.argmax(ke))
    # decays after the pour: the last value is far below the peak and the tail keeps falling
    assert ke[-1] < 1e-3 * ke[peak]
    assert ke[-1] < ke[-10]
    # study's stiffness: overlaps far below 1 % of the small diameter
    assert e.max_overlap() < 0.01 * sc.bed.d_small
    bed = A.measure_settled_bed(p.position, p.radius, p.kind, sc.wall_top, sc.L_x, sc.L_z)
    print(f"packing {bed.packing_fraction:.3f} depth {bed.depth * 1e3:.1f} mm target {sc.h * 1e3:.1f} mm "
          f"max overlap {e.max_overlap() / sc.bed.d_small:.2e} d_S, ke {ke[peak]:.2e} -> {ke[-1]:.2e} J")
    assert 0.55 <= bed.packing_fraction <= 0.65, bed.packing_fraction
    # the measured depth is close to the target set by the particle count at phi = 0.62
    assert abs(bed.depth - sc.h) < 0.15 * sc.h, (bed.depth, sc.h)
    e.close()
