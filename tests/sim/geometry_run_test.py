"""Whole runs beyond the periodic slab: the tiny annulus (particles conserved,
every one between its walls over a pass, the measurements in channel
coordinates) and the tiny scene's inclined blade."""
import numpy as np
import pytest

from bladeseg import analysis as A
from bladeseg import config as S
from bladeseg import kinds as K
from bladeseg.build import blade_layout
from bladeseg.io import flow as F
from bladeseg.sim.measure import observed, run_window
from bladeseg.sim.run import Run


@pytest.mark.slow
def test_annulus_pass_conserves_particles_between_its_walls(tmp_path):
    scene = S.preset("annulus-tiny").with_overrides({"run.passes": 1})
    run = Run.create(scene, tmp_path / "ring")
    before = run.engine.particles()
    run.run(1)
    p = run.engine.particles()
    ch = scene.channel
    np.testing.assert_array_equal(np.bincount(p.kind, minlength=K.N_KINDS),
                                  np.bincount(before.kind, minlength=K.N_KINDS))
    r, theta = ch.polar(p.position)
    bed = ~p.is_kinematic
    # centres inside the channel; surfaces into the walls by no more than the largest contact overlap
    overlap = run.engine.max_overlap()
    assert np.all(r[bed] > ch.r_inner) and np.all(r[bed] < ch.r_outer)
    assert np.all(r[bed] - p.radius[bed] > ch.r_inner - overlap - 1e-12)
    assert np.all(r[bed] + p.radius[bed] < ch.r_outer + overlap + 1e-12)
    assert np.all(p.position[bed, 1] > 0)
    # one pass is one revolution, to the rounding of L_z / (v_b dt) to whole steps
    blade = p.kind == K.BLADE
    _, theta0 = ch.polar(before.position[blade])
    turn = scene.blade.speed / ch.r_mid * scene.steps_per_pass * scene.dt - 2 * np.pi
    assert abs(turn) < scene.blade.speed * scene.dt / ch.r_mid
    np.testing.assert_allclose(theta[blade], theta0 + turn, atol=1e-9)
    m = run.metrics_arrays()
    assert np.isfinite(m["segregation_index"]).all()
    assert m["blade_z"][-1] == pytest.approx(ch.r_mid * (theta0[0] + turn), abs=1e-9)
    # measurements see the channel: Y_CM from the unrolled state is the recorded one
    seen = observed(scene, p)
    assert seen.position[bed, 0].min() > 0 and seen.position[bed, 0].max() < scene.L_x
    _, c, solid, index = A.radial_concentration(seen.position, seen.radius, seen.kind, scene.L_x)
    assert solid.sum() == pytest.approx(np.sum(4 / 3 * np.pi * p.radius[bed] ** 3), rel=1e-12)
    assert -1 < index < 1
    # the radial recorder: every record, its index the one measured outside the blade window
    radial = F.read_radial(run.out_dir)
    assert list(radial["passes"]) == [0, 1] and np.isfinite(radial["radial_index"]).all()
    window = run_window(scene, m["blade_z"][-1])
    outside = A.radial_concentration(seen.position, seen.radius, seen.kind, scene.L_x,
                                     mask=window.outside(seen.position))[3]
    assert radial["radial_index"][-1] == pytest.approx(outside, rel=1e-12)
    run.close()
    # its figure: c_L across the channel and the radial index per pass
    from bladeseg.viz import figures as FG
    report = FG.figure_report(run.out_dir, only=["radial", "ycm"])
    assert set(report.figures) == {"radial", "ycm"} and report.skipped == {}
    assert report.figures["radial"].axes[1].lines[0].get_ydata()[-1] == pytest.approx(outside, rel=1e-12)


@pytest.mark.slow
@pytest.mark.long  # CI: the inclined blade's layout and window (tests/build/geometry_test.py)
def test_inclined_blade_pass_keeps_its_lean_and_its_bed(tmp_path):
    scene = S.preset("tiny-incline+30").with_overrides({"run.passes": 1})
    run = Run.create(scene, tmp_path / "lean")
    run.run(1)
    p = run.engine.particles()
    assert np.all((p.position[:, 1] >= 0) & (p.position[:, 1] <= S.build_box(scene).ly))
    layout = blade_layout(scene)
    z = p.position[p.kind == K.BLADE, 2].reshape(layout.ny, layout.nx)[:, 0]
    rel = (z - z[0] + 0.5 * scene.L_z) % scene.L_z - 0.5 * scene.L_z
    np.testing.assert_allclose(rel, layout.row_offsets() - layout.row_offsets()[0], atol=1e-12)
    m = run.metrics_arrays()
    assert np.isfinite(m["segregation_index"]).all() and len(m["segregation_index"]) == 2
    run.close()
