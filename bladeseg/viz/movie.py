"""Movies from rendered frames: MP4 (H.264 through imageio-ffmpeg) or GIF;
a run's movie from its frames or snapshots; the run's movie writer.

    from bladeseg.viz.movie import frames_from_dir, write_movie
    write_movie(frames_from_dir("outputs/run/frames"), "outputs/run/movie.mp4", fps=20)

:func:`write_run_movie` makes ``RUN_DIR/movie.mp4`` (``bladeseg movie``);
:class:`MovieWriter` does so at the end of a run that wrote frames.

Frames may be image arrays (H, W, 3|4, uint8 or floats in [0, 1]) or image
file paths, in any mix, and are streamed: an MP4 of any length is written
without holding the frames in memory (GIFs are assembled in memory by Pillow,
one palette byte per pixel, so keep them short).

A movie is written to a temporary file beside its target and renamed over it
only when complete (:func:`bladeseg.io.atomic.replacing`): a frame that
cannot be read, a full disk or a kill leave the movie that was there as it
was. An unreadable frame stops the movie with one line naming the frame (it
is not skipped: a movie silently shorter than its frames would pass for a
whole one).
"""
from __future__ import annotations

import os
import re
import time
from pathlib import Path

import numpy as np

from bladeseg.errors import RunError
from bladeseg.io.atomic import replacing
from bladeseg.sim.triggers import Never
from bladeseg.sim.writer import Writer
from bladeseg.viz.frames import FRAME_PATTERN, FRAMES_DIR
from bladeseg.viz.run_view import DEFAULT_WIDTH
from bladeseg.viz.snapshots import run_name, snapshot_frames, snapshot_paths

__all__ = ["MP4_SUFFIXES", "GIF_SUFFIXES", "frames_from_dir", "even_size", "write_movie", "run_frame_paths",
           "write_run_movie", "MovieWriter", "UnreadableFrame"]

MP4_SUFFIXES = (".mp4", ".m4v", ".mov", ".mkv")
GIF_SUFFIXES = (".gif",)


def frames_from_dir(directory, pattern="*.png") -> list:
    """Image files in ``directory`` matching ``pattern``, in numeric order
    (``frame_2.png`` before ``frame_10.png``)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"no frame directory {directory}")

    def natural_key(path):
        return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]

    return sorted((p for p in directory.glob(pattern) if p.is_file()), key=natural_key)


def even_size(width, height) -> tuple:
    """The largest even (width, height) not above the given one (H.264 with
    4:2:0 chroma needs even dimensions)."""
    width, height = int(width), int(height)
    if width < 2 or height < 2:
        raise ValueError(f"frame size {width}x{height} is too small for a movie")
    return width - width % 2, height - height % 2


class UnreadableFrame(RunError):
    """A frame file that cannot be read as an image (the message names it)."""


def _read_frame(path) -> np.ndarray:
    import imageio.v3 as iio
    try:
        return iio.imread(path)
    except Exception as err:  # imageio and Pillow raise many types for one cause: a damaged file
        raise UnreadableFrame(f"frame {path} cannot be read ({type(err).__name__}: {err})") from None


def _as_rgb8(frame) -> np.ndarray:
    if isinstance(frame, (str, os.PathLike)):
        frame = _read_frame(frame)
    image = np.asarray(frame)
    if image.dtype != np.uint8:
        if np.issubdtype(image.dtype, np.floating):
            image = (np.clip(image, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        else:
            raise ValueError(f"frames must be uint8 or float images, got dtype {image.dtype}")
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"frames must be (H, W, 3) or (H, W, 4), got shape {image.shape}")
    return np.ascontiguousarray(image[:, :, :3])


def _fit(image, size, pad_to_even):
    """Resize to ``size`` (width, height); with ``size`` None, only pad an odd
    edge by repeating the last row/column (no resampling of the content)."""
    height, width = image.shape[:2]
    if size is None:
        if pad_to_even and (width % 2 or height % 2):
            image = np.pad(image, ((0, height % 2), (0, width % 2), (0, 0)), mode="edge")
        return image
    if (width, height) == tuple(size):
        return image
    from PIL import Image
    return np.asarray(Image.fromarray(image).resize(tuple(size), Image.LANCZOS))


def write_movie(frames, path, fps=20, size=None, quality=8, loop=0) -> int:
    """Write ``frames`` to ``path`` (.mp4/.m4v/.mov/.mkv via H.264, or .gif);
    return the number of frames written.

    ``frames``: an iterable of image arrays or image paths, or a directory of
    numbered PNGs (see :func:`frames_from_dir`). ``size``: (width, height) to
    resize every frame to; for H.264 it is rounded down to even numbers. By
    default the first frame's size is kept (an odd edge is padded by one
    pixel for H.264) and later frames of another size are resized to it.
    ``quality``: imageio-ffmpeg's 0-10 scale. ``loop``: GIF loop count (0 =
    forever). GIFs store identical consecutive frames once, shown longer;
    the count returned is of the frames stored.
    """
    if isinstance(frames, (str, os.PathLike)) and Path(frames).is_dir():
        frames = frames_from_dir(frames)
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MP4_SUFFIXES + GIF_SUFFIXES:
        raise ValueError(f"unsupported movie type {suffix!r}; use one of {MP4_SUFFIXES + GIF_SUFFIXES}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    is_video = suffix in MP4_SUFFIXES
    target = None
    if size is not None:
        target = even_size(*size) if is_video else (int(size[0]), int(size[1]))
    path.parent.mkdir(parents=True, exist_ok=True)

    iterator = iter(frames)
    try:
        try:
            first = _fit(_as_rgb8(next(iterator)), target, is_video)
        except StopIteration:
            raise ValueError("no frames to write") from None
        target = (first.shape[1], first.shape[0])

        def fitted():
            yield first
            for frame in iterator:
                yield _fit(_as_rgb8(frame), target, is_video)

        with replacing(path, keep_suffix=True) as tmp:  # the suffix tells ffmpeg the container
            if is_video:
                count = _write_h264(fitted(), tmp, fps, quality)
            else:
                count = _write_gif(fitted(), tmp, fps, loop)
    except UnreadableFrame as err:
        kept = "the one there is kept" if path.exists() else "none is written"
        raise UnreadableFrame(f"{err}; {path} is not written ({kept}): write that frame again, or remove "
                              f"it to leave it out of the movie") from None
    return count


def _write_h264(frames, path, fps, quality) -> int:
    import imageio.v2 as imageio
    # macro_block_size=1: sizes are already even; imageio's default (16) would rescale.
    writer = imageio.get_writer(str(path), format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                pixelformat="yuv420p", quality=quality, macro_block_size=1,
                                ffmpeg_log_level="error")
    count = 0
    try:
        for frame in frames:
            writer.append_data(frame)
            count += 1
    finally:
        writer.close()
    return count


def _write_gif(frames, path, fps, loop) -> int:
    from PIL import Image
    # Adaptive palette per frame: a fixed web palette bands the sphere shading.
    images = [Image.fromarray(frame).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
              for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], loop=loop,
                   duration=max(20, int(round(1000.0 / fps))), optimize=False, disposal=1)
    # Pillow merges identical consecutive frames into one shown longer: count what was stored.
    with Image.open(path) as written:
        return int(getattr(written, "n_frames", 1))


# ---------------------------------------------------------------------------- a run's movie

def run_frame_paths(run_dir) -> list[Path]:
    """The run's frame PNGs (``frames/frame_NNNNNN.png``) in order."""
    directory = Path(run_dir) / FRAMES_DIR
    if not directory.is_dir():
        return []
    return frames_from_dir(directory, FRAME_PATTERN)


def write_run_movie(run_dir, out=None, *, fps=20, size=None, source="auto", gif=False, mode="side",
                    color_by="species", backend="auto") -> dict:
    """``movie.mp4`` (and ``movie.gif`` with ``gif``) in ``run_dir`` from its
    frames (``source="frames"``), its snapshots rendered on the fly
    (``"snapshots"``), or frames when it has them (``"auto"``). ``size``:
    (width, height) of the movie (default: the frames' own). Returns
    ``{"source", "frames", "paths"}``."""
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "movie.mp4"
    frames = run_frame_paths(run_dir) if source in ("auto", "frames") else []
    if source == "frames" and not frames:
        raise FileNotFoundError(f"{run_dir} has no frames ({run_dir / FRAMES_DIR}); run with --frames-every, "
                                f"or make the movie from the snapshots (--from snapshots)")
    used = "frames" if frames else "snapshots"
    if used == "snapshots" and not snapshot_paths(run_dir):
        raise FileNotFoundError(f"{run_dir} has neither frames nor snapshots (not a bladeseg run directory?)")
    name = run_name(run_dir)

    def source_frames():
        if used == "frames":
            return iter(frames)
        width, height = (size[0], size[1]) if size else (DEFAULT_WIDTH, None)
        return snapshot_frames(run_dir, width=width, height=height, mode=mode, color_by=color_by,
                               backend=backend, label=name)

    paths = []
    count = write_movie(source_frames(), out, fps=fps, size=size)
    paths.append(out)
    if gif:
        gif_path = out.with_suffix(".gif")
        write_movie(source_frames(), gif_path, fps=fps, size=size)
        paths.append(gif_path)
    return {"source": used, "frames": count, "paths": paths}


class MovieWriter(Writer):
    """Assembles ``movie.mp4`` (and ``movie.gif`` with ``gif``) from the run's
    frames when :meth:`Run.run` ends, unless it was interrupted or the run
    directory has no frames. Its trigger is :class:`~bladeseg.sim.triggers.Never`:
    it writes nothing while the run advances."""

    name = "movie"

    def __init__(self, fps=20, gif=False):
        super().__init__(Never())
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.fps, self.gif = fps, bool(gif)

    def write(self, run, moment, record) -> None:
        """Nothing: the movie is made in :meth:`finish`."""

    def finish(self, run, interrupted: bool) -> None:
        # Run.make_movie is False with ``--no-movie`` (or a stand-in run without the attribute: make it)
        if interrupted or not getattr(run, "make_movie", True) or not run_frame_paths(run.out_dir):
            return
        t0 = time.perf_counter()
        try:
            result = write_run_movie(run.out_dir, fps=self.fps, source="frames", gif=self.gif)
        except UnreadableFrame as err:  # a movie must not fail a finished run
            run.log(f"movie: not written: {err}; then 'bladeseg movie {run.out_dir}'")
            return
        run.log(f"movie: {result['paths'][0].name} from {result['frames']} frames at "
                f"{self.fps} fps ({time.perf_counter() - t0:.1f} s)")

    def __repr__(self):
        return f"MovieWriter(fps={self.fps}{', gif=True' if self.gif else ''})"
