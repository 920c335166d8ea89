"""A parameter explorer for notebooks: controls for the scene's main knobs
that launch quick runs, show frames while they run and ``Y_CM`` when they
end, the runs compared side by side; and a live engine whose blade speed a
slider changes between step batches. ::

    from bladeseg.viz.explorer import Explorer, LiveBlade
    explorer = Explorer("tiny", passes=2, out="outputs/explorer")
    explorer.widget()                 # the controls, the launch button, the output
    live = LiveBlade("tiny", out="outputs/explorer-live")
    live.widget()                     # play/pause, the blade-speed slider, the frame

The logic is here and the widgets only call it: :meth:`Explorer.launch` is
what the button calls, :meth:`LiveBlade.set_speed` and :meth:`LiveBlade.advance`
what the slider and the play control call. ipywidgets is imported only when
widgets are made, so the package works without it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np

from bladeseg import config as S
from bladeseg.errors import BladesegError

__all__ = ["Control", "CONTROLS", "overrides_for", "scene_for", "RunResult", "Explorer", "LiveBlade",
           "blade_positions", "values_of"]


@dataclass(frozen=True)
class Control:
    """One explorer control: its name, its label, the scene key it sets and the box's step."""
    name: str
    label: str
    key: str
    step: float


CONTROLS: tuple = (
    Control("height_ratio", "h/h_b (bed depth over blade height)", "blade.height_ratio", 0.5),
    Control("speed", "blade speed v_b [m/s]", "blade.speed", 0.05),
    Control("depth", "bed depth h/d_L", "bed.depth_over_dL", 0.5),
    Control("size_ratio", "size ratio d_L/d_S", "bed.d_large", 0.25),
    Control("large_fraction", "large fraction c_L", "bed.large_fraction", 0.05),
    Control("friction", "friction mu", "contact.friction", 0.05),
)
"""The controls, in display order. ``size_ratio`` sets ``bed.d_large`` to
``size_ratio * bed.d_small`` (the small spheres keep their size)."""


def values_of(scene: S.Scene) -> dict:
    """The controls' values in ``scene`` (name -> number)."""
    values = {}
    for c in CONTROLS:
        section, key = c.key.split(".")
        values[c.name] = float(getattr(getattr(scene, section), key))
    values["size_ratio"] = values["size_ratio"] / scene.bed.d_small
    return values


def overrides_for(values: dict, base: S.Scene) -> list:
    """``key=value`` overrides of the controls' ``values`` (name -> number) for ``base``."""
    out = []
    for c in CONTROLS:
        if c.name not in values:
            continue
        v = float(values[c.name])
        if c.name == "size_ratio":
            v = v * base.bed.d_small
        out.append(f"{c.key}={v!r}")
    return out


def scene_for(base: Union[str, S.Scene], values: dict, passes: int, label: str) -> S.Scene:
    """``base`` (a preset name or a Scene) with the controls' ``values``, ``passes``
    passes, no frames on disk and the name ``label``. ConfigError for a bad value."""
    scene = S.preset(base) if isinstance(base, str) else base
    over = overrides_for(values, scene) + [f"run.passes={int(passes)}", f'name="{label}"']
    return scene.with_overrides(over)


@dataclass
class RunResult:
    """One finished explorer run: its label, the control values, ``Y_CM`` by pass and the fit."""
    label: str
    values: dict
    passes: np.ndarray
    ycm: np.ndarray
    fit: dict = field(default_factory=dict)
    run_dir: Optional[Path] = None

    def row(self) -> dict:
        """The run as a row of the comparison table."""
        row = {"run": self.label, **self.values}
        row["Y_CM last"] = float(self.ycm[-1]) if len(self.ycm) else math.nan
        row["Y_CM rise"] = float(self.ycm[-1] - self.ycm[0]) if len(self.ycm) else math.nan
        row["tau"] = self.fit.get("tau", math.nan)
        row["fit ok"] = bool(self.fit.get("exponential_ok", False))
        return row


def _widgets():
    try:
        import ipywidgets
    except ImportError:
        raise BladesegError("the explorer's controls need ipywidgets: pip install -e '.[notebook]'") from None
    return ipywidgets


def _show_in(output, obj):
    """Display ``obj`` in the widget ``output`` (or inline without one)."""
    from IPython.display import display
    if output is None:
        display(obj)
    else:
        with output:
            display(obj)


class Explorer:
    """Quick runs of ``base`` with the controls' values, ``passes`` passes each,
    in ``out/run-<k>``; every finished run is kept in :attr:`results` for the
    comparison (:meth:`table`, :meth:`figure`)."""

    def __init__(self, base: Union[str, S.Scene] = "tiny", passes: int = 2, out="outputs/explorer",
                 width: int = 640):
        self.base = S.preset(base) if isinstance(base, str) else base
        self.passes, self.out, self.width = int(passes), Path(out), width
        self.values = values_of(self.base)
        self.results: list = []
        self.messages: list = []
        self.controls: dict = {}
        self.output = None
        self.button = None

    def widget(self):
        """The controls (one number box per :data:`CONTROLS` entry), the launch
        button and the output area, as one ipywidgets box."""
        w = _widgets()
        style = {"description_width": "16em"}
        self.controls = {c.name: w.FloatText(value=self.values[c.name], step=c.step, description=c.label,
                                             style=style, layout=w.Layout(width="26em")) for c in CONTROLS}
        self.button = w.Button(description=f"run {self.passes} passes", button_style="primary")
        self.button.on_click(lambda _button: self.launch_from_controls())
        self.output = w.Output()
        return w.VBox([*self.controls.values(), self.button, self.output])

    def launch_from_controls(self) -> Optional[RunResult]:
        """What the button does: read the controls, then :meth:`launch`."""
        for name, control in self.controls.items():
            self.values[name] = control.value
        return self.launch(dict(self.values))

    def say(self, text: str):
        """A line in the output area (kept in :attr:`messages`)."""
        self.messages.append(text)
        if self.output is None:
            print(text)
        else:
            self.output.append_stdout(text + "\n")

    def launch(self, values: Optional[dict] = None) -> Optional[RunResult]:
        """Run ``values`` (default: the current ones) for :attr:`passes` passes,
        the frame and ``Y_CM`` updated after each pass; returns the result, or
        None with one line in the output area when the values are refused."""
        from bladeseg import Run
        from bladeseg.viz.notebook import NotebookWatcher
        values = dict(self.values if values is None else values)
        label = f"run-{len(self.results) + 1}"
        try:
            scene = scene_for(self.base, values, self.passes, label)
            run = Run.create(scene, self.out / label, overwrite=True, frames=False, progress=False,
                             console=False)
        except (BladesegError, ValueError) as err:
            self.say(f"bladeseg: error: {err} (change the value and run again)")
            return None
        try:
            run.remove_writer("figures")  # a quick look: the comparison draws Y_CM; figures/ would cost seconds
            watcher = NotebookWatcher(every=1, width=self.width)
            if self.output is not None:
                with self.output:
                    self._run(run, watcher)
            else:
                self._run(run, watcher)
            m = run.metrics_arrays()
            result = RunResult(label, values, np.asarray(m["pass"]), np.asarray(m["segregation_index"]),
                               dict(run.last_fit or {}), run.out_dir)
        except BladesegError as err:
            self.say(f"bladeseg: error: {label}: {err}")
            return None
        finally:
            run.close()
        self.results.append(result)
        self.say(f"{label}: Y_CM {result.ycm[0]:.3f} -> {result.ycm[-1]:.3f} in {self.passes} passes")
        return result

    @staticmethod
    def _run(run, watcher):
        watcher.show(run, run.metrics[-1])
        run.pass_callbacks.append(watcher)
        run.run()

    def table(self):
        """The runs side by side: a pandas DataFrame when pandas is there, else a list of rows."""
        rows = [r.row() for r in self.results]
        try:
            import pandas as pd
        except ImportError:
            return rows
        return pd.DataFrame(rows).set_index("run") if rows else pd.DataFrame(rows)

    def figure(self):
        """``Y_CM(N)`` of every run, overlaid (a matplotlib Figure)."""
        from bladeseg.viz.figures_base import new_figure
        fig = new_figure()
        ax = fig.add_subplot()
        for r in self.results:
            ax.plot(r.passes, r.ycm, "o-", label=r.label)
        ax.set_xlabel("passes N")
        ax.set_ylabel("$Y_{CM}$")
        if self.results:
            ax.legend()
        return fig


def blade_positions(engine) -> np.ndarray:
    """Positions (n, 3) of the blade's spheres, in tag order."""
    from bladeseg.kinds import BLADE
    p = engine.particles()
    return p.position[p.kind == BLADE]


class LiveBlade:
    """A settled bed of ``base`` whose blade runs while a slider sets its speed:
    :meth:`advance` steps the engine ``batch`` steps and redraws the frame;
    :meth:`set_speed` takes effect from the next batch (``Engine.set_blade_velocity``:
    the blade continues from where it stands). Nothing is recorded: this is a
    look at the flow, not a run."""

    def __init__(self, base: Union[str, S.Scene] = "tiny", out="outputs/explorer-live", batch: int = 100,
                 width: int = 640):
        from bladeseg import Run
        scene = S.preset(base) if isinstance(base, str) else base
        self.run = Run.create(scene, out, passes=1, overwrite=True, frames=False, progress=False, console=False)
        self.engine, self.scene = self.run.engine, self.run.scene
        self.batch, self.width = int(batch), width
        self.speed = float(self.engine.blade_velocity[2])
        self.output = None
        self.slider = None
        self.play = None
        self.failed: Optional[BaseException] = None

    def set_speed(self, speed: float):
        """The blade moves at ``speed`` (m/s, along +z) from now on."""
        self.speed = float(speed)
        self.engine.set_blade_velocity((0.0, 0.0, self.speed))

    def advance(self, batches: int = 1) -> Optional[np.ndarray]:
        """Step ``batches`` batches; show and return the frame (None, with one
        line in the output, once the engine has stopped with an error)."""
        from bladeseg.viz.notebook import current_frame
        from bladeseg.viz.renderer import png_bytes
        if self.failed is not None:
            return None
        try:
            self.engine.step(self.batch * int(batches))
        except BladesegError as err:  # e.g. a sphere thrown out of the box by a fast blade
            self.failed = err
            if self.play is not None:
                self.play.playing = False
            self._say(f"bladeseg: error: {err} (make a new LiveBlade to start again)")
            return None
        image = current_frame(self.engine, self.scene, width=self.width)
        if self.output is not None:
            from IPython.display import Image
            self.output.clear_output(wait=True)
            _show_in(self.output, Image(data=png_bytes(image), format="png"))
            self.output.append_stdout(f"t = {self.engine.time:.3f} s, v_b = {self.speed:.3f} m/s\n")
        return image

    def widget(self, max_speed: float = 1.0, interval_ms: int = 300):
        """Play/pause (one batch per tick), the blade-speed slider and the frame."""
        w = _widgets()
        self.slider = w.FloatSlider(value=self.speed, min=0.0, max=max_speed, step=0.05,
                                    description="v_b [m/s]", continuous_update=False)
        self.slider.observe(lambda change: self.set_speed(change["new"]), names="value")
        self.play = w.Play(value=0, min=0, max=10 ** 6, interval=interval_ms, description="run")
        self.play.observe(lambda change: self.advance(), names="value")
        self.output = w.Output()
        return w.VBox([w.HBox([self.play, self.slider]), self.output])

    def _say(self, text: str):
        if self.output is None:
            print(text)
        else:
            self.output.append_stdout(text + "\n")

    def close(self):
        self.run.close()
