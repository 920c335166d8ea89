"""Movies from frames: MP4 and GIF writing, frame directories in numeric order."""
import imageio.v2 as imageio_v2
import imageio.v3 as iio
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg.viz import movie
from bladeseg.viz import renderer as render

W, H = 320, 180
BOX = (0.02, 0.03, 0.08)          # L_x, L_y, L_z [m]
# (x, y, z, radius, kind): a small bed with a blade, enough for frames that differ.
SCENE = np.array([
    (0.010, 0.018, 0.015, 0.004, K.LARGE),
    (0.008, 0.010, 0.040, 0.002, K.SMALL),
    (0.010, 0.0033, 0.065, 0.0011, K.BLADE),
    (0.010, 0.0011, 0.025, 0.0011, K.WALL),
])
POSITION, RADIUS, KIND = SCENE[:, :3], SCENE[:, 3], SCENE[:, 4].astype(np.int32)
BLADE = K.BLADE


@pytest.fixture(scope="module")
def numpy_side():
    return render.FrameRenderer(W, H, mode="side", backend="numpy")


def test_write_movie_mp4_and_gif(tmp_path):
    # Odd-sized frames of known grey levels.
    frames = [np.full((91, 161, 3), 40 * i, np.uint8) for i in range(5)]
    mp4 = tmp_path / "m.mp4"
    assert movie.write_movie(frames, mp4, fps=10) == 5
    reader = imageio_v2.get_reader(mp4, format="FFMPEG")
    assert reader.count_frames() == 5
    assert reader.get_meta_data()["size"] == (162, 92)           # padded to even
    assert abs(reader.get_meta_data()["fps"] - 10) < 1e-6
    for i in range(5):
        assert abs(reader.get_data(i).mean() - 40 * i) < 6
    reader.close()
    resized = tmp_path / "r.mp4"
    assert movie.write_movie(iter(frames), resized, size=(101, 51)) == 5
    reader = imageio_v2.get_reader(resized, format="FFMPEG")
    assert reader.get_meta_data()["size"] == (100, 50) and reader.count_frames() == 5
    reader.close()
    gif = tmp_path / "m.gif"
    assert movie.write_movie(frames, gif, fps=10) == 5
    stack = iio.imread(gif, index=None)
    assert stack.shape[:3] == (5, 91, 161)
    assert abs(stack[3][..., :3].mean() - 120) < 3
    with pytest.raises(ValueError, match="no frames"):
        movie.write_movie([], tmp_path / "empty.mp4")


def test_frames_from_dir_numeric_order_and_movie_from_pngs(tmp_path, numpy_side):
    frames_dir = tmp_path / "frames"
    for i in (10, 2, 1):
        pos = POSITION.copy()
        pos[KIND == BLADE, 2] = 0.005 * i
        numpy_side.save(frames_dir / f"frame_{i}.png", pos, RADIUS, KIND, BOX)
    (frames_dir / "notes.txt").write_text("not a frame")
    paths = movie.frames_from_dir(frames_dir)
    assert [p.name for p in paths] == ["frame_1.png", "frame_2.png", "frame_10.png"]
    out = tmp_path / "from_dir.mp4"
    assert movie.write_movie(frames_dir, out, fps=5) == 3
    reader = imageio_v2.get_reader(out, format="FFMPEG")
    assert reader.count_frames() == 3 and reader.get_meta_data()["size"] == (W, H)
    reader.close()
