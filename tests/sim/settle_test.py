"""A poured bidisperse bed settles with the study's contact parameters
(t_c = 0.5 ms, epsilon = 0.8, mu = 0.4, dt = t_c/50). Each bound comes from
physics, computed in the test from the spec's contact law
(k_n = [(pi/t_c)^2 + gamma_n^2] m_eff, gamma_n = -ln(epsilon)/t_c):

* at rest: the kinetic energy per bed particle is below m_S g delta_1, the
  work of lifting a small sphere by the overlap its own weight makes on a
  small-small contact (delta_1 = m_S g / k_n): the motion left could not lift
  a particle out of the dent its weight makes; and it is still falling;
* overlaps: the mean contact force at the bottom is about the weight of a
  column of the bed over one small sphere's cross-section, rho phi g h d_S^2;
  the largest of N_c contact forces from the exponential tail of granular
  force distributions is about ln(N_c) times the mean, and twice that covers
  the crudeness of the column estimate; the softest pair (two spheres of
  0.9 d_S) turns it into an overlap;
* packing: a random packing of frictional spheres, between random loose
  packing (0.55) and the random close packing of a 2:1 size mixture (< 0.70);
* depth: mass conservation, depth phi_measured = h phi_target, to within a
  small radius (the free surface is rough on the particle scale).

``python3 -m pytest -q -s tests/sim/settle_test.py`` prints the measured
values beside their bounds (docs/validation.md quotes them).
"""
import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import kinds as K
from bladeseg.sim import settle as prepare
from bladeseg import config as S

G = 9.8


@pytest.mark.physics
@pytest.mark.long  # beyond CI's time budget (every run in CI settles its bed through the cache code)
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
    bed = A.measure_settled_bed(p.position, p.radius, p.kind, sc.wall_top, sc.L_x, sc.L_z)

    tc, eps, rho, d_s = sc.contact.contact_time, sc.contact.restitution, sc.bed.density, sc.bed.d_small
    kn_per_m_eff = (np.pi / tc) ** 2 + (np.log(eps) / tc) ** 2
    m_s = rho * np.pi / 6 * d_s ** 3
    at_rest = m_s * G * (m_s * G / (kn_per_m_eff * m_s / 2))
    m_soft = rho * np.pi / 6 * (0.9 * d_s) ** 3  # smallest small sphere (10 % polydispersity)
    mean_force = rho * bed.packing_fraction * G * sc.h * d_s ** 2
    overlap_bound = 2 * np.log(e.contact_count()) * mean_force / (kn_per_m_eff * m_soft / 2)
    mass_conserving = sc.h * sc.bed.packing_fraction / bed.packing_fraction
    print(f"packing {bed.packing_fraction:.3f} (0.55-0.70); depth {bed.depth * 1e3:.2f} mm "
          f"(mass conservation {mass_conserving * 1e3:.2f} +- {d_s / 2 * 1e3:.1f} mm); max overlap "
          f"{e.max_overlap() / d_s:.2e} d_S (bound {overlap_bound / d_s:.2e}); KE per particle "
          f"{max(ke):.2e} J at the peak -> {ke[-1]:.2e} J (at rest below {at_rest:.2e} J)")

    assert ke[-1] < at_rest, (ke[-1], at_rest)
    assert ke[-1] < ke[-10]
    assert e.max_overlap() < overlap_bound, (e.max_overlap(), overlap_bound)
    assert 0.55 <= bed.packing_fraction <= 0.70, bed.packing_fraction
    assert abs(bed.depth - mass_conserving) < d_s / 2, (bed.depth, mass_conserving)
    e.close()
