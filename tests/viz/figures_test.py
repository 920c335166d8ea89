"""The run figures on synthetic inputs with known content: what each figure
draws equals its input in the documented units (h_b, v_b, mm), the axes say
their units, the files are valid PNG/SVG, one per figure and format, a
missing input skips its figure with a reason, and the figures writer draws
them when a run ends. The inputs come from ``support.fake_run_dir`` (the
repo's own writers) or are built here; the expected values are the inputs
transformed by hand, never the code's own output."""
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from matplotlib.collections import QuadMesh
from matplotlib.patches import Rectangle
from matplotlib.quiver import Quiver

from support import fake_run_dir

from bladeseg import config as S
from bladeseg.analysis import exponential_model
from bladeseg.errors import RunError
from bladeseg.io import flow as F
from bladeseg.viz import figures as FG
from bladeseg.viz.figures_writer import FiguresWriter


@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    path = tmp_path_factory.mktemp("fake_run")
    return path, fake_run_dir(path)


def by_gid(ax, gid):
    found = [a for a in ax.get_children() if a.get_gid() == gid]
    assert len(found) == 1, (gid, [a.get_gid() for a in ax.get_children()])
    return found[0]


def labels(fig):
    return [t for ax in fig.axes for t in (ax.get_xlabel(), ax.get_ylabel()) if t]


def assert_units(fig):
    """Every labelled axis names its unit ([-] for a ratio)."""
    found = labels(fig)
    assert found and all("[" in t and "]" in t for t in found), found


def test_velocity_field_arrows_colour_and_blade_in_blade_units(fake):
    path, inp = fake
    sc, f = inp["scene"], inp["field"]
    fig = FG.figure_report(path, only=["velocity_field"]).figures["velocity_field"]
    ax = fig.axes[0]
    q = [c for c in ax.get_children() if isinstance(c, Quiver)]
    assert len(q) == 1
    q = q[0]
    # positions: cell centres over h_b; arrows: the lab-frame velocity over v_b; empty cells masked
    Z, Yc = np.meshgrid(f["z_rel"] / sc.h_b, f["y"] / sc.h_b)
    np.testing.assert_allclose(q.X, Z.ravel(), rtol=1e-12)
    np.testing.assert_allclose(q.Y, Yc.ravel(), rtol=1e-12)
    empty = (f["count"] == 0).ravel()
    assert np.array_equal(np.asarray(q.Umask), empty)       # matplotlib keeps the mask apart
    U, V = np.ma.masked_array(q.U, q.Umask), np.ma.masked_array(q.V, q.Umask)
    # rigid rotation about (0, h_b) at v_b/h_b: U = -(y - h_b)/h_b, V = z_rel/h_b exactly
    np.testing.assert_allclose(U.compressed(), (-(Yc - 1.0)).ravel()[~empty], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(V.compressed(), Z.ravel()[~empty], rtol=1e-12, atol=1e-15)
    mesh = [c for c in ax.get_children() if isinstance(c, QuadMesh)][0]
    speed = np.hypot(-(Yc - 1.0), Z)
    np.testing.assert_allclose(np.ma.masked_invalid(mesh.get_array()).compressed(), speed.ravel()[~empty],
                               rtol=1e-12)
    blade = by_gid(ax, "blade")
    assert isinstance(blade, Rectangle)
    assert blade.get_x() + blade.get_width() / 2 == pytest.approx(0.0, abs=1e-15)
    assert blade.get_y() == 0.0 and blade.get_height() == 1.0            # wall top to h_b
    assert blade.get_width() == pytest.approx(sc.blade.diameter / sc.h_b)
    assert "h_b" in ax.get_xlabel() and "h_b" in ax.get_ylabel()
    assert_units(fig)


def test_velocity_field_range_keeps_only_the_cells_inside():
    z = np.array([-2.0, -1.0, 0.0, 1.0, 2.0]) * 1e-3
    y = np.array([1.0, 2.0]) * 1e-3
    v_z = np.arange(10.0).reshape(2, 5)
    fig = FG.velocity_field_figure(z, y, v_z, -v_z, h_b=1e-3, v_b=2.0, z_range=(-1e-3, 1e-3))
    q = [c for c in fig.axes[0].get_children() if isinstance(c, Quiver)][0]
    np.testing.assert_allclose(q.X, np.tile([-1.0, 0.0, 1.0], 2))
    np.testing.assert_allclose(q.U, v_z[:, 1:4].ravel() / 2.0)
    with pytest.raises(ValueError, match="n_y, n_z"):
        FG.velocity_field_figure(z, y, v_z.T, v_z.T, h_b=1e-3, v_b=1.0)


def test_profiles_lines_are_the_input_profiles_in_mm(fake):
    path, inp = fake
    fig = FG.run_figures(path, only=["profiles"])["profiles"]
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("profile_pass")}
    # 7 records, at most 6 drawn, the first and the last always
    assert "profile_pass0" in lines and f"profile_pass{inp['N'][-1]}" in lines and len(lines) == 6
    for gid, line in lines.items():
        n = int(gid[len("profile_pass"):])
        np.testing.assert_allclose(line.get_xdata(), inp["c_large"][n], rtol=1e-12)
        np.testing.assert_allclose(line.get_ydata(), inp["y"] * 1e3, rtol=1e-12)
    assert "[mm]" in ax.get_ylabel() and "c_L" in ax.get_xlabel()
    assert_units(fig)
    # the chosen passes only, and a shape mismatch is refused
    fig = FG.profiles_figure(inp["y"], inp["c_large"], inp["N"], show=[1, 3])
    assert sorted(ln.get_gid() for ln in fig.axes[0].get_lines()) == ["profile_pass1", "profile_pass3"]
    with pytest.raises(ValueError, match="passes, heights"):
        FG.profiles_figure(inp["y"], inp["c_large"][:, :-1], inp["N"])


def test_ycm_points_and_fit_curve(fake):
    path, inp = fake
    fig = FG.run_figures(path, only=["ycm"])["ycm"]
    ax = fig.axes[0]
    points = by_gid(ax, "ycm")
    np.testing.assert_allclose(points.get_xdata(), inp["N"])
    np.testing.assert_allclose(points.get_ydata(), inp["Y"], rtol=1e-15)
    # the series is the exact exponential with tau = 2.5, Y_max = 0.75: the drawn fit is that curve
    fit = by_gid(ax, "fit")
    n = fit.get_xdata()
    np.testing.assert_allclose(fit.get_ydata(), exponential_model(n, 0.05, 0.75, 2.5), atol=1e-6)
    assert "describes the series" in ax.get_title()
    assert_units(fig)
    whole = FG.ycm_figure(inp["N"], inp["Y"], None, Y_whole_bed=inp["Y"] / 2)
    np.testing.assert_allclose(by_gid(whole.axes[0], "ycm_whole_bed").get_ydata(), inp["Y"] / 2)


def test_trajectories_per_band_and_species(fake):
    path, inp = fake
    sc, tr = inp["scene"], inp["tracks"]
    figs = FG.run_figures(path, only=["trajectories"])
    assert list(figs) == ["trajectories_pass0002"]
    fig = figs["trajectories_pass0002"]
    axes = np.array(fig.axes).reshape(3, 2)          # rows: bands, top first; columns: small, large
    for k in range(6):
        # bands are listed top first already, so band b is row b; species s is column s
        ax = axes[tr["band"][k], tr["species"][k]]
        line = by_gid(ax, f"tracer_{k}")
        np.testing.assert_allclose(line.get_xdata(), (tr["z"][:, k] - tr["z0"][k]) / sc.h_b, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(line.get_ydata(), (tr["y"][:, k] - tr["y0"][k]) / sc.h_b, rtol=1e-12, atol=1e-15)
    # tracer 5 crossed z = L_z: drawn unwrapped, a continuous path (no jump of L_z / h_b)
    assert np.abs(np.diff(by_gid(axes[2, 1], "tracer_5").get_xdata())).max() < 1.0
    assert "0.877" in axes[0, 0].get_title() and "small" in axes[0, 0].get_title()
    assert "large" in axes[2, 1].get_title()
    assert_units(fig)


def test_bump_lines_relative_to_the_level_in_hb(fake):
    path, inp = fake
    sc, b = inp["scene"], inp["bump"]
    fig = FG.run_figures(path, only=["bump"])["bump"]
    ax = fig.axes[0]
    for n in inp["N"]:
        line = by_gid(ax, f"bump_pass{n}")
        np.testing.assert_allclose(line.get_xdata(), b["z_rel"] / sc.h_b, rtol=1e-12)
        np.testing.assert_allclose(line.get_ydata(), (b["height"][n] - b["level"][n]) / sc.h_b, rtol=1e-12,
                                   atol=1e-15)
    right = [a for a in fig.axes if any(c.get_gid() == "bump_height" for c in a.get_children())][0]
    # the synthetic bump peaks at 0.3 h_b (1 + 0.2 N) at the centre bins: the largest bin of a
    # Gaussian of width 4 mm sampled 1 mm from its centre is exp(-1/16) of the peak
    np.testing.assert_allclose(by_gid(right, "bump_height").get_ydata(),
                               0.3 * (1 + 0.2 * inp["N"]) * math.exp(-1 / 16), rtol=1e-12)
    assert_units(fig)


def test_mean_speed_and_layer(fake):
    path, inp = fake
    figs = FG.run_figures(path, only=["mean_speed", "layer"])
    line = by_gid(figs["mean_speed"].axes[0], "mean_speed")
    np.testing.assert_allclose(line.get_xdata(), inp["N"][1:])
    np.testing.assert_allclose(line.get_ydata(), inp["speed"], rtol=1e-15)
    assert "-1.55" in figs["mean_speed"].axes[0].get_title()
    ax = figs["layer"].axes[0]
    mesh = by_gid(ax, "thickness")
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(inp["layer"]["thickness"].shape),
                               inp["layer"]["thickness"] * 1e3, rtol=1e-12)
    np.testing.assert_allclose(by_gid(ax, "blade_z").get_xdata(), inp["layer"]["blade_z"] * 1e3)
    # the wavelength of layer.csv (L_z / 2) in mm
    assert f"{inp['scene'].L_z / 2 * 1e3:.1f} mm" in ax.get_title()
    for fig in figs.values():
        assert_units(fig)


def test_files_one_per_figure_and_format_valid_png_and_svg(fake, tmp_path):
    path, _ = fake
    report = FG.write_run_figures(path)
    names = ["ycm", "profiles", "velocity_field", "trajectories_pass0002", "bump", "mean_speed", "layer"]
    assert list(report.figures) == names and report.skipped == {}
    expected = sorted(path / "figures" / f"{n}.{fmt}" for n in names for fmt in ("png", "svg"))
    assert sorted(report.paths) == expected
    assert sorted((path / "figures").iterdir()) == expected
    for p in expected:
        if p.suffix == ".png":
            image = iio.imread(p)
            assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
            assert image[..., :3].std() > 10                      # not a blank image
        else:
            root = ET.parse(p).getroot()
            assert root.tag.endswith("svg")


def test_missing_inputs_skip_with_reasons_and_remove_stale_files(fake, tmp_path):
    src, _ = fake
    path = tmp_path / "run"
    fake_run_dir(path)
    FG.write_figures(path, formats="png", only=["ycm", "profiles", "bump", "mean_speed"])
    assert (path / "figures" / "bump.png").exists()
    (path / "flow" / F.BUMP_NPZ).unlink()
    (path / "flow" / F.trajectory_name(2)).unlink()
    (path / "profiles.npz").unlink()
    report = FG.write_run_figures(path, formats=["png"], only=["ycm", "profiles", "trajectories", "bump"])
    assert report.skipped == {"profiles": "no profiles.npz", "trajectories": "no flow/trajectories_passNNNN.npz",
                              "bump": "no flow/bump.npz"}
    # no stale figure of a missing input; a figure left out of `only` is left alone
    assert sorted(p.stem for p in (path / "figures").iterdir()) == ["mean_speed", "ycm"]
    assert any(line.startswith("skipped bump: no flow/bump.npz") for line in report.lines())
    # an input of the wrong layout: skipped with a reason, the other figures still drawn
    np.savez(path / "flow" / F.LAYER_NPZ, passes=np.arange(3), z=np.arange(4.0), thickness=np.zeros((2, 2)))
    report = FG.figure_report(path)
    assert "layer" in report.skipped and "thickness must be" in report.skipped["layer"]
    assert "ycm" in report.figures


def test_not_a_run_directory_and_bad_names(tmp_path):
    with pytest.raises(RunError, match="not a directory"):
        FG.run_figures(tmp_path / "missing")
    with pytest.raises(RunError, match="not a bladeseg run directory"):
        FG.run_figures(tmp_path)
    with pytest.raises(ValueError, match="unknown figure nope"):
        FG.check_names(["nope"])
    with pytest.raises(ValueError, match="gif"):
        FG.parse_formats("png,gif")


class RunStandIn:
    def __init__(self, out_dir):
        self.out_dir, self.lines = out_dir, []

    def log(self, message):
        self.lines.append(message)


def test_figures_writer_draws_at_the_end_not_when_interrupted(tmp_path):
    fake_run_dir(tmp_path, passes=3, flow=False)
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "bump.svg").write_text("<svg/>")       # of an earlier run in this directory
    (tmp_path / "figures" / "notes.txt").write_text("mine")        # not a figure: kept
    run = RunStandIn(tmp_path)
    writer = FiguresWriter(formats="png")
    writer.attach(run)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["notes.txt"]
    (tmp_path / "figures" / "notes.txt").unlink()
    run.lines.clear()
    writer.finish(run, interrupted=True)
    assert not any((tmp_path / "figures").iterdir()) and "interrupted" in run.lines[0]
    writer.finish(run, interrupted=False)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["profiles.png", "ycm.png"]
    assert any(line.startswith("figures: skipped velocity_field: no flow/velocity_field.npz") for line in run.lines)


def test_comparison_of_several_runs(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    fake_run_dir(a, passes=3, flow=False)
    fake_run_dir(b, passes=5, flow=False)
    fig, skipped = FG.ycm_comparison_from_runs([a, b, tmp_path])
    assert list(skipped) == [str(tmp_path)]
    ax = fig.axes[0]
    np.testing.assert_allclose(by_gid(ax, "ycm_0").get_xdata(), np.arange(4))
    np.testing.assert_allclose(by_gid(ax, "ycm_1").get_xdata(), np.arange(6))
    paths, _ = FG.write_comparison([a, b], formats="svg")
    assert paths == [tmp_path / "ycm_comparison.svg"] and ET.parse(paths[0]).getroot().tag.endswith("svg")


def test_every_run_gets_the_figures_writer_last():
    from bladeseg.sim.start import attach_writers

    class Stand:
        def __init__(self):
            self.writers, self.out_dir, self.scene = [], Path("/nonexistent-run"), S.preset("tiny")

        def add_writer(self, w):
            self.writers.append(w)

        def log(self, message):
            pass

    from bladeseg.sim.outputs import FitWriter, PassLogWriter
    run = Stand()
    attach_writers(run, [FitWriter(), PassLogWriter()], frames=False)
    assert [type(w).__name__ for w in run.writers] == ["FitWriter", "PassLogWriter", "FiguresWriter"]
    assert run.writers[-1].formats == ("png", "svg")


def test_figures_need_no_pyplot_and_show_in_notebooks(fake):
    path, _ = fake
    code = ("import sys\n"
            "import bladeseg.viz.figures as FG\n"
            "assert 'matplotlib' not in sys.modules\n"
            f"figs = FG.run_figures({str(path)!r})\n"
            "assert len(figs) == 7 and 'matplotlib.pyplot' not in sys.modules\n"
            "png = figs['ycm']._repr_png_()\n"
            "assert png[:8] == bytes([137, 80, 78, 71, 13, 10, 26, 10])\n"
            "print('ok')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
