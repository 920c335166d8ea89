"""Renderer tests on small frames (320 x 180) (movies: movie_test.py).

A hand-placed scene in a small box is rendered and the pixel at each sphere's
projected centre is classified by colour: large blue, small gold, blade red,
wall grey, background white. Depth order (a sphere behind another is hidden),
periodic images across z = L_z, sizes to scale, overlays, colour maps, the
fallback and imgui.ini hygiene are checked for the GGUI backend (skipped only
when Vulkan is unavailable) and the numpy backend.
"""
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.viz import benchmark, colours, ggui, overlays
from bladeseg.viz import renderer as render

REPO = Path(__file__).resolve().parents[2]
W, H = 320, 180
BOX = (0.02, 0.03, 0.08)          # L_x, L_y, L_z [m]
L, S, WALL, BLADE = K.LARGE, K.SMALL, K.WALL, K.BLADE

# (x, y, z, radius, kind). The side view looks along +x: smaller x is nearer.
SCENE = np.array([
    (0.010, 0.018, 0.015, 0.004, L),    # 0 large, in front of 1
    (0.016, 0.018, 0.015, 0.002, S),    # 1 small, hidden behind 0
    (0.008, 0.010, 0.040, 0.002, S),    # 2 small, in front of 3
    (0.015, 0.010, 0.040, 0.004, L),    # 3 large, behind 2, its rim visible
    (0.005, 0.022, 0.055, 0.002, S),    # 4 small, alone
    (0.010, 0.0033, 0.065, 0.0011, BLADE),
    (0.010, 0.0055, 0.065, 0.0011, BLADE),
    (0.010, 0.0077, 0.065, 0.0011, BLADE),
    (0.010, 0.0011, 0.005, 0.0011, WALL),
    (0.010, 0.0011, 0.025, 0.0011, WALL),
    (0.010, 0.0011, 0.045, 0.0011, WALL),
    (0.010, 0.024, 0.0785, 0.004, L),   # 11 large straddling z = L_z: image at z < 0
])
POSITION, RADIUS, KIND = SCENE[:, :3], SCENE[:, 3], SCENE[:, 4].astype(np.int32)

# World points whose pixel must show a class: (point, class).
EXPECTED = [
    ((0.0, 0.018, 0.015), "large"),           # 0 hides the small sphere 1
    ((0.0, 0.010, 0.040), "small"),           # 2 in front of 3
    ((0.0, 0.010, 0.0433), "large"),          # rim of 3 beyond 2
    ((0.0, 0.022, 0.055), "small"),
    ((0.0, 0.0055, 0.065), "blade"),
    ((0.0, 0.0077, 0.065), "blade"),
    ((0.0, 0.0011, 0.025), "wall"),
    ((0.0, 0.0011, 0.045), "wall"),
    ((0.0, 0.024, 0.0790), "large"),          # 11 itself
    ((0.0, 0.024, 0.0008), "large"),          # 11's periodic image at the left end
    ((0.0, 0.024, -0.0012), "background"),    # 11's image clipped at the bed's left end
    ((0.0, 0.024, 0.0812), "background"),     # 11 itself clipped at the right end
    ((0.0, 0.026, 0.035), "background"),
    ((0.0, 0.004, 0.055), "background"),
    ((0.0, 0.015, 0.0275), "background"),
]

PALETTE = {
    "large": colours.SPECIES_RGB[L], "small": colours.SPECIES_RGB[S],
    "wall": colours.SPECIES_RGB[WALL], "blade": colours.SPECIES_RGB[BLADE],
    "background": colours.BACKGROUND_RGB,
}
_NAMES = list(PALETTE)
_COLOURS = np.array([PALETTE[n] for n in _NAMES]) * 255.0


def classify(pixels) -> np.ndarray:
    """Nearest palette class per pixel, 'other' when nothing is within 60/255."""
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 3)
    distance = np.linalg.norm(pixels[:, None, :] - _COLOURS[None], axis=2)
    nearest = distance.argmin(axis=1)
    names = np.array(_NAMES + ["other"])
    return names[np.where(distance.min(axis=1) < 60.0, nearest, len(_NAMES))]


def classes_at(renderer, image, points):
    pix = np.floor(renderer.project(points)).astype(int)
    assert np.all((pix[:, 0] >= 0) & (pix[:, 0] < image.shape[1])
                  & (pix[:, 1] >= 0) & (pix[:, 1] < image.shape[0])), pix
    return classify(image[pix[:, 1], pix[:, 0]])


def ggui_reason():
    return ggui.ggui_unavailable_reason()


needs_ggui = pytest.mark.skipif(ggui_reason() is not None,
                                reason=f"GGUI/Vulkan unavailable here: {ggui_reason()}")

OVERLAYS = dict(pass_number=7, time=12.5, y_cm_index=0.321, blade_z=0.065)


@pytest.fixture(scope="module")
def numpy_side():
    return render.FrameRenderer(W, H, mode="side", backend="numpy")


@pytest.fixture(scope="module")
def ggui_side():
    if ggui_reason() is not None:
        pytest.skip(f"GGUI/Vulkan unavailable here: {ggui_reason()}")
    renderer = render.FrameRenderer(W, H, mode="side", backend="ggui")
    yield renderer
    renderer.close()


def _check_known_scene(renderer):
    image = renderer.render(POSITION, RADIUS, KIND, BOX, overlays=OVERLAYS)
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    points = np.array([p for p, _ in EXPECTED])
    got = classes_at(renderer, image, points)
    want = np.array([c for _, c in EXPECTED])
    assert list(got) == list(want), list(zip(got, want))
    return image


def test_numpy_backend_pixel_classes(numpy_side):
    assert numpy_side.backend == "numpy"
    _check_known_scene(numpy_side)


@needs_ggui
def test_ggui_backend_pixel_classes(ggui_side):
    assert ggui_side.backend == "ggui"
    _check_known_scene(ggui_side)


@needs_ggui
def test_backends_agree_pixel_by_pixel(numpy_side, ggui_side):
    a = numpy_side.render(POSITION, RADIUS, KIND, BOX, overlays=OVERLAYS)
    b = ggui_side.render(POSITION, RADIUS, KIND, BOX, overlays=OVERLAYS)
    assert numpy_side.layout.bed_box == ggui_side.layout.bed_box
    points = np.array([p for p, _ in EXPECTED])
    assert list(classes_at(numpy_side, a, points)) == list(classes_at(ggui_side, b, points))
    differing = classify(a) != classify(b)
    # Only anti-aliasing-free disc edges may differ, a pixel here and there.
    assert differing.mean() < 0.002, differing.mean()


def test_side_view_is_orthographic_and_to_scale(numpy_side):
    # One large sphere alone: its disc spans 2 r * scale pixels whatever its depth x.
    for x in (0.002, 0.018):
        image = numpy_side.render([[x, 0.015, 0.04]], [0.004], [L], BOX)
        # Shading darkens the rim away from the palette: count every non-background pixel.
        blue = (classify(image) != "background").reshape(H, W)
        blue[:numpy_side.layout.bands["top"]] = False
        blue[H - numpy_side.layout.bands["bottom"]:] = False
        scale = numpy_side.camera.pixels_per_m
        expected_area = np.pi * (0.004 * scale) ** 2
        assert abs(blue.sum() - expected_area) < 0.04 * expected_area
        cols = np.nonzero(blue.any(axis=0))[0]
        assert abs((cols.max() - cols.min() + 1) - 2 * 0.004 * scale) <= 1.5
        centre = numpy_side.project([[x, 0.015, 0.04]])[0]
        assert abs(0.5 * (cols.max() + cols.min() + 1) - centre[0]) <= 1.0
    # z runs left to right over the bed box, y upwards.
    left, top, right, bottom = numpy_side.layout.bed_box
    corners = numpy_side.project([[0, 0, 0], [0, BOX[1], BOX[2]]])
    assert np.allclose(corners[0], [left, bottom]) and np.allclose(corners[1], [right, top])


@needs_ggui
def test_ggui_sphere_sizes_match_numpy_in_both_modes():
    spheres = np.array([[0.010, 0.015, 0.02], [0.010, 0.012, 0.06]])
    radii, kind = np.array([0.004, 0.002]), np.array([L, S])
    for mode in ("side", "perspective"):
        counts = {}
        for backend in ("ggui", "numpy"):
            with render.FrameRenderer(W, H, mode=mode, backend=backend, legend=False) as r:
                image = r.render(spheres, radii, kind, BOX)
                classes = classify(image)
                counts[backend] = ((classes == "large").sum(), (classes == "small").sum())
                got = classes_at(r, image, spheres)
                assert list(got) == ["large", "small"], (mode, backend, got)
        for g, n in zip(counts["ggui"], counts["numpy"]):
            assert n > 20 and abs(g - n) <= 0.05 * n + 2, (mode, counts)


def test_perspective_mode_numpy():
    with render.FrameRenderer(W, H, mode="perspective", backend="numpy") as r:
        image = r.render(POSITION, RADIUS, KIND, BOX, overlays=OVERLAYS)
        # Unoccluded from the viewpoint: the front-most small sphere 4 and a blade sphere.
        got = classes_at(r, image, POSITION[[4, 7]])
        assert list(got) == ["small", "blade"]
        classes = classify(image)
        for name in ("large", "small", "wall", "blade"):
            assert (classes == name).sum() > 5, name
        # The domain's projection lies inside the frame, clear of the overlay bands.
        left, top, right, bottom = r.layout.bed_box
        bands = r.layout.bands
        assert left >= 0 and right <= W and top >= bands["top"] and bottom <= H - bands["bottom"]


@needs_ggui
def test_perspective_mode_ggui_matches_numpy():
    images = {}
    for backend in ("ggui", "numpy"):
        with render.FrameRenderer(W, H, mode="perspective", backend=backend) as r:
            images[backend] = classify(r.render(POSITION, RADIUS, KIND, BOX, overlays=OVERLAYS))
    assert (images["ggui"] != images["numpy"]).mean() < 0.01


def _overlay_free(backend):
    return render.FrameRenderer(W, H, mode="side", backend=backend, legend=False,
                                scale_bar=None, blade_marker=False)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("ggui", marks=needs_ggui)])
def test_overlays_drawn_in_their_places(backend):
    with render.FrameRenderer(W, H, mode="side", backend=backend) as r, _overlay_free(backend) as bare:
        image = r.render(POSITION, RADIUS, KIND, BOX, overlays=OVERLAYS)
        plain = bare.render(POSITION, RADIUS, KIND, BOX)
        layout = r.layout
        bands = layout.bands
        white = np.all(plain == 255, axis=2)
        changed = np.any(image != plain, axis=2)
        # Each overlay lies in its stated place, over background, and paints something.
        boxes = dict(text=layout.text_box, scale=layout.scale_bar_box, legend=layout.legend_box,
                     marker=layout.blade_marker_box)
        for name, (x0, y0, x1, y1) in boxes.items():
            assert 0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H, (name, boxes[name])
            assert changed[y0:y1, x0:x1].sum() > 10, name
        x0, y0, x1, y1 = layout.text_box
        assert y1 <= bands["top"] and x0 < W // 4            # top left
        assert white[y0:y1, x0:x1].all()
        x0, y0, x1, y1 = layout.scale_bar_box
        assert y0 >= H - bands["bottom"] - 2 and x1 < W // 2  # bottom left
        x0, y0, x1, y1 = layout.legend_box
        assert y0 >= H - bands["bottom"] - 2 and x1 == W - bands["side"]  # bottom right
        assert x0 > layout.scale_bar_box[2]                  # clear of the scale bar
        # Nothing outside the overlay boxes changed.
        inside = np.zeros_like(changed)
        for x0, y0, x1, y1 in boxes.values():
            inside[max(0, y0):y1, max(0, x0):x1] = True
        assert not (changed & ~inside).any()
        # The blade marker sits over the blade's column, above and below the bed.
        x0, y0, x1, y1 = layout.blade_marker_box
        blade_col = r.project([[0.0, 0.0, 0.065]])[0, 0]
        assert abs(0.5 * (x0 + x1) - blade_col) <= 1.5
        assert y0 < layout.bed_box[1] and y1 > layout.bed_box[3]
        marker_px = image[y0:y1, x0:x1].reshape(-1, 3)
        assert np.any(np.all(marker_px == colours.MARKER_RGB, axis=1))
        # Dark text pixels in the status line, and the scale bar is 10 mm long.
        assert (image[layout.text_box[1]:layout.text_box[3], layout.text_box[0]:layout.text_box[2]]
                < 80).all(axis=2).sum() > 20
        bar_row = H - bands["bottom"] // 2
        black = np.nonzero(np.all(image[bar_row] == 0, axis=1))[0]
        assert abs((black.max() - black.min() + 1) - 0.01 * r.camera.pixels_per_m) <= 2


def test_overlay_text_content():
    assert overlays.overlay_text(dict(pass_number=7, time=12.5, y_cm_index=0.321)) == \
        "pass 7   t = 12.50 s   Y_CM = 0.321"
    assert overlays.overlay_text({}) == ""
    with pytest.raises(ValueError, match="unknown overlay"):
        render.FrameRenderer(W, H, backend="numpy").render(POSITION, RADIUS, KIND, BOX,
                                                           overlays=dict(pass_numbr=1))


def test_blade_marker_defaults_to_blade_spheres(numpy_side):
    numpy_side.render(POSITION, RADIUS, KIND, BOX)
    x0, _, x1, _ = numpy_side.layout.blade_marker_box
    assert abs(0.5 * (x0 + x1) - numpy_side.project([[0, 0, 0.065]])[0, 0]) <= 1.5
    numpy_side.render(POSITION[KIND != BLADE], RADIUS[KIND != BLADE], KIND[KIND != BLADE], BOX)
    assert numpy_side.layout.blade_marker_box is None


@pytest.mark.parametrize("backend", ["numpy", pytest.param("ggui", marks=needs_ggui)])
def test_colour_by_speed_and_displacement(backend):
    import matplotlib
    pos = np.array([[0.01, 0.012, 0.02], [0.01, 0.012, 0.05], [0.01, 0.005, 0.065]])
    rad, kind = np.array([0.003, 0.003, 0.0011]), np.array([S, L, BLADE])
    velocity = np.array([[0, 0, 0.0], [0.6, 0, 0.8], [0, 0, 0.1]])     # speeds 0, 1, 0.1
    with render.FrameRenderer(W, H, backend=backend, color_by="speed", color_range=(0, 1)) as r:
        image = r.render(pos, rad, kind, BOX, velocity=velocity)
        pix = np.floor(r.project(pos)).astype(int)
        centre = image[pix[:, 1], pix[:, 0]].astype(float)
        viridis = matplotlib.colormaps["viridis"]
        assert np.abs(centre[0] - 255 * np.array(viridis(0.0)[:3])).max() < 12
        assert np.abs(centre[1] - 255 * np.array(viridis(1.0)[:3])).max() < 12
        assert classify(centre[2])[0] == "blade"          # kinematic spheres keep their colour
        with pytest.raises(ValueError, match="velocity"):
            r.render(pos, rad, kind, BOX)
    with render.FrameRenderer(W, H, backend=backend, color_by="displacement",
                              color_range=(-0.002, 0.002)) as r:
        image = r.render(pos, rad, kind, BOX, displacement=np.array([-0.002, 0.002, 0.0]))
        centre = image[pix[:, 1], pix[:, 0]].astype(float)
        coolwarm = matplotlib.colormaps["coolwarm"]
        assert np.abs(centre[0] - 255 * np.array(coolwarm(0.0)[:3])).max() < 12
        assert np.abs(centre[1] - 255 * np.array(coolwarm(1.0)[:3])).max() < 12


def test_input_validation(numpy_side):
    with pytest.raises(ValueError, match="rows"):
        numpy_side.render(POSITION, RADIUS[:-1], KIND, BOX)
    with pytest.raises(ValueError, match="kind codes"):
        numpy_side.render(POSITION, RADIUS, np.full(len(KIND), 7), BOX)
    with pytest.raises(ValueError, match="box"):
        numpy_side.render(POSITION, RADIUS, KIND, (0.1, 0.2))
    with pytest.raises(ValueError, match="mode"):
        render.FrameRenderer(W, H, mode="top", backend="numpy")


@needs_ggui
def test_ggui_reuses_window_and_grows_fields(ggui_side):
    backend = ggui_side._backend
    window = backend.window
    ggui_side.render(POSITION, RADIUS, KIND, BOX)
    first_capacity = backend.capacity
    assert first_capacity >= len(KIND)
    frames = ggui_side.timing.frames
    # A later frame with other content shows only that content (nothing accumulates) ...
    many = benchmark.plausible_bed(first_capacity + 500, box=BOX, d_large=0.004, d_small=0.002,
                                d_wall=0.0011, blade_z=0.03)
    crowded = ggui_side.render(many["position"], many["radius"], many["kind"], BOX)
    assert backend.window is window and backend.capacity > first_capacity
    assert backend.capacity >= len(many["kind"])
    # ... and repeating a frame repeats it exactly (lights, particles do not pile up).
    again_a = ggui_side.render(POSITION, RADIUS, KIND, BOX)
    again_b = ggui_side.render(POSITION, RADIUS, KIND, BOX)
    assert np.array_equal(again_a, again_b)
    assert not np.array_equal(crowded, again_a)
    assert (classify(again_a) == "background").mean() > 0.5
    assert ggui_side.timing.frames == frames + 3
    assert 0 < ggui_side.timing.seconds_per_frame < 10


def test_timing_and_save(tmp_path, numpy_side):
    path = numpy_side.save(tmp_path / "sub" / "frame.png", POSITION, RADIUS, KIND, BOX,
                           overlays=OVERLAYS)
    back = iio.imread(path)
    assert back.shape[:2] == (H, W)
    assert np.array_equal(back[:, :, :3], numpy_side.render(POSITION, RADIUS, KIND, BOX,
                                                            overlays=OVERLAYS))
    assert numpy_side.timing.frames >= 2 and numpy_side.timing.last_s > 0


def test_render_snapshot_file(tmp_path):
    npz = tmp_path / "snap.npz"
    np.savez(npz, position=POSITION, radius=RADIUS, kind=KIND, box=np.array(BOX),
             pass_number=4, time=9.5, segregation_index=0.25, blade_z=0.03,
             velocity=np.zeros_like(POSITION))
    out = tmp_path / "snap.png"
    renderer = render.FrameRenderer(W, H, backend="numpy")
    image = render.render_snapshot_file(npz, out, renderer=renderer)
    assert iio.imread(out).shape[:2] == (H, W)
    direct = renderer.render(POSITION, RADIUS, KIND, BOX,
                             overlays=dict(pass_number=4, time=9.5, y_cm_index=0.25, blade_z=0.03))
    assert np.array_equal(image, direct)
    # The blade marker follows the file's blade_z, not the blade spheres at z = 0.065.
    x0, _, x1, _ = renderer.layout.blade_marker_box
    assert abs(0.5 * (x0 + x1) - renderer.project([[0, 0, 0.03]])[0, 0]) <= 1.5
    # Keyword arguments build a renderer when none is given.
    small = render.render_snapshot_file(npz, None, width=160, height=90, backend="numpy")
    assert small.shape == (90, 160, 3)


def test_show_displays_png_inline(monkeypatch, numpy_side):
    """IPython is not a dependency: a stand-in ``IPython.display`` (its
    ``Image`` keeps ``data``, ``display`` records what it is given) exercises
    the inline path whether or not IPython is installed."""
    display_module = types.ModuleType("IPython.display")

    class Image:
        def __init__(self, data=None, format=None):
            self.data, self.format = data, format

    display_module.Image = Image
    ipython_module = types.ModuleType("IPython")
    ipython_module.display = display_module
    monkeypatch.setitem(sys.modules, "IPython", ipython_module)
    monkeypatch.setitem(sys.modules, "IPython.display", display_module)
    image = numpy_side.render(POSITION, RADIUS, KIND, BOX)
    shown = []
    monkeypatch.setattr(display_module, "display", lambda obj: shown.append(obj), raising=False)
    assert render.show(image) is None
    assert len(shown) == 1 and np.array_equal(iio.imread(shown[0].data)[:, :, :3], image)


def test_show_without_ipython_returns_png(monkeypatch, capsys, numpy_side):
    image = numpy_side.render(POSITION, RADIUS, KIND, BOX)
    monkeypatch.setitem(sys.modules, "IPython.display", None)   # makes the import fail
    monkeypatch.setitem(sys.modules, "IPython", None)
    data = render.show(image)
    assert np.array_equal(iio.imread(data)[:, :, :3], image)
    assert "IPython is not installed" in capsys.readouterr().err


def _run_python(code, cwd, env=None, timeout=120):
    environment = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    environment.update(env or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=environment,
                          capture_output=True, text=True, timeout=timeout)


@needs_ggui
def test_no_imgui_ini_left_in_working_directory(tmp_path):
    # One renderer closed explicitly, one dropped, one left for interpreter exit.
    result = _run_python("""
        import gc, os
        from bladeseg import runtime
        from bladeseg.viz import renderer as render
        runtime.init(arch="cpu", precision="f64", threads=1)
        args = ([[0.01, 0.01, 0.01]], [0.004], [1], (0.02, 0.02, 0.02))
        for how in ("close", "drop", "exit"):
            r = render.FrameRenderer(64, 36, backend="ggui")
            r.render(*args)
            if how == "close":
                r.close()
            elif how == "drop":
                del r
                gc.collect()
            assert not os.path.exists("imgui.ini"), how
        print("rendered")
    """, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "rendered" in result.stdout
    assert not (tmp_path / "imgui.ini").exists()
    assert os.listdir(tmp_path) == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses the Vulkan loader's ICD override")
def test_falls_back_to_numpy_without_vulkan(tmp_path):
    missing = str(tmp_path / "no_such_icd.json")
    result = _run_python("""
        from bladeseg import runtime
        from bladeseg.viz import renderer as render
        runtime.init(arch="cpu", precision="f64", threads=1)
        r = render.FrameRenderer(64, 36, backend="auto")
        print("backend", r.backend)
        image = r.render([[0.01, 0.01, 0.01]], [0.004], [1], (0.02, 0.02, 0.02))
        print("shape", image.shape)
        r2 = render.FrameRenderer(64, 36, backend="auto")
        try:
            render.FrameRenderer(64, 36, backend="ggui")
        except RuntimeError as error:
            print("ggui refused:", error)
    """, cwd=tmp_path, env=dict(VK_ICD_FILENAMES=missing, VK_DRIVER_FILES=missing))
    assert result.returncode == 0, result.stderr
    assert "backend numpy" in result.stdout and "shape (36, 64, 3)" in result.stdout
    assert "ggui refused:" in result.stdout and "mesa-vulkan-drivers" in result.stdout
    # One clear message with the fix, printed once however many renderers fall back.
    assert result.stderr.count("using the numpy renderer") == 1
    assert "apt-get install mesa-vulkan-drivers libvulkan1" in result.stderr
