"""``bladeseg view`` under Xvfb: the window opens, keys act, the screenshot shows the bed.

The viewer runs in its own process (Taichi 1.7.4 GGUI keeps one window per
process safely), with ``--max-frames`` and a scripted ``--keys`` sequence so
it exits by itself. Skipped only when Xvfb is not installed (Debian: xvfb).
"""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.viz import colours

XVFB = shutil.which("Xvfb")
VIEW = [sys.executable, "-m", "bladeseg", "view", "--preset", "tiny", "--threads", "2"]


@pytest.fixture(scope="module")
def display():
    if XVFB is None:
        pytest.skip("Xvfb is not installed (Debian/Ubuntu: apt-get install xvfb)")
    for number in range(71, 99):
        if not Path(f"/tmp/.X11-unix/X{number}").exists() and not Path(f"/tmp/.X{number}-lock").exists():
            break
    else:
        pytest.skip("no free X display number in :71-:98")
    proc = subprocess.Popen([XVFB, f":{number}", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    socket = Path(f"/tmp/.X11-unix/X{number}")
    deadline = time.monotonic() + 20
    while not socket.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"Xvfb :{number} did not start")
        time.sleep(0.1)
    yield f":{number}"
    proc.terminate()
    proc.wait(timeout=10)


def _env(tmp_path, display=None):
    env = dict(os.environ, BLADESEG_CACHE=str(tmp_path / "cache"))
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    if display:
        env["DISPLAY"] = display
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[2]), env.get("PYTHONPATH", "")])
    return env


def _classes(image):
    palette = {name: np.array(colours.SPECIES_RGB[code]) * 255 for name, code in
               (("large", K.LARGE), ("small", K.SMALL), ("wall", K.WALL), ("blade", K.BLADE))}
    palette["background"] = np.array(colours.BACKGROUND_RGB) * 255
    pixels = image.reshape(-1, 3).astype(float)
    names = list(palette)
    distance = np.stack([np.linalg.norm(pixels - palette[n], axis=1) for n in names], axis=1)
    nearest = np.where(distance.min(axis=1) < 60, distance.argmin(axis=1), -1)
    return {n: int((nearest == i).sum()) for i, n in enumerate(names)}


def test_viewer_runs_under_xvfb_and_takes_a_screenshot(display, tmp_path):
    shot = tmp_path / "shot.png"
    work = tmp_path / "work"
    work.mkdir()
    # n: one chunk then paused; + speeds the blade up; c twice and back to species
    # is three presses (species -> speed -> displacement -> species); s: screenshot.
    proc = subprocess.run(VIEW + ["--size", "320x180", "--steps-per-frame", "10", "--max-frames", "8",
                                  "--keys", "n,+,c,c,c,s", "--screenshot", str(shot)],
                          cwd=work, env=_env(tmp_path, display), capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert shot.exists()
    image = iio.imread(shot)
    assert image.shape == (180, 320, 3)
    counts = _classes(image)
    for name in ("large", "small", "wall", "blade", "background"):
        assert counts[name] > 20, counts
    # paused after 'n': the clock moved by one chunk of 10 steps (dt = 0.2 ms) from the settled 0.6 s
    assert "t = 0.602 s" in proc.stdout, proc.stdout
    assert proc.stdout.count(f"screenshot: {shot}") == 2       # 's' and the last frame
    assert not (work / "imgui.ini").exists()


def test_viewer_without_a_display_says_so(tmp_path):
    proc = subprocess.run(VIEW + ["--max-frames", "1"], cwd=tmp_path, env=_env(tmp_path),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "no display" in lines[0] and "bladeseg view" in lines[0]


def test_viewer_keys_without_a_window():
    """Key handling on a stub engine: pause, speed factor, colour cycle."""
    from bladeseg.viz import live
    from bladeseg import config as S

    class Engine:
        def __init__(self):
            self.velocities, self.steps = [], 0

        def set_blade_velocity(self, v):
            self.velocities.append(tuple(v))

        def step(self, n):
            self.steps += n

    class Viewer(live.LiveViewer):
        def __init__(self):                     # no particles, no window
            self.engine, self.scene = Engine(), S.preset("tiny")
            self.speed, self.travel, self.paused, self.quit = 0.4, 0.0, False, False
            self.steps_per_frame, self.image = 5, None
            self.renderer = type("R", (), {"color_by": "species"})()

    v = Viewer()
    for key in live.parse_keys("space,+,+,-,c,n,q"):
        v.press(key)
    assert v.paused and v.quit and v.engine.steps == 5
    assert v.engine.velocities[-1] == pytest.approx((0.0, 0.0, 0.4 * 1.25))
    assert v.renderer.color_by == "speed"
    assert live.parse_keys("space, Esc ,plus") == [" ", "Escape", "+"]
