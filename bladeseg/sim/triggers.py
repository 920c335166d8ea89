"""When a writer fires: triggers evaluated by the run loop (after HOOMD-blue's
``hoomd.trigger``).

The run loop stops at three kinds of moments and asks every attached writer's
trigger whether it fires there:

* ``"start"``: once per :meth:`~bladeseg.sim.run.Run.run` call, before the
  first step (the blade's start, or the point a resume continues from);
* ``"step"``: after a chunk of steps (a chunk never jumps over a step that a
  trigger asks for through :meth:`Trigger.next_step`);
* ``"pass"``: at the end of a pass, once the pass is measured (N = 0, the
  settled bed, is a ``"pass"`` moment too).

A trigger is a callable ``trigger(moment) -> bool``. Triggers that keep a
schedule (the next simulated time to fire at, the wall time of the last firing)
hold it in :meth:`Trigger.state` so checkpoints keep it and a resumed run fires
exactly where the uninterrupted one would.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Optional, Sequence

__all__ = ["Moment", "Trigger", "EveryPasses", "AtPasses", "FinalPass", "AtStart", "EverySimSeconds",
           "EveryWallMinutes", "Any", "Never"]

MOMENT_KINDS = ("start", "step", "pass")


@dataclass(frozen=True)
class Moment:
    """Where the run is when triggers are asked.

    ``kind``: ``"start"``, ``"step"`` or ``"pass"``; ``step``: the engine's
    step count; ``time``: simulated seconds; ``pass_number``: passes completed
    (at a ``"pass"`` moment, the pass just measured); ``target_passes``: the
    pass the current :meth:`Run.run` call ends at; ``step_seconds``: the
    engine's ``dt``."""
    kind: str
    step: int
    time: float
    pass_number: int
    target_passes: int
    step_seconds: float

    @property
    def at_pass_end(self) -> bool:
        return self.kind == "pass"


class Trigger:
    """Base class: subclasses implement :meth:`__call__`; the others have defaults."""

    def __call__(self, moment: Moment) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def next_step(self, moment: Moment) -> Optional[int]:
        """The next step at which this trigger may fire between pass ends (the
        loop stops there), or None when it does not fire on steps."""
        return None

    def fired(self, moment: Moment) -> None:
        """Called once the writer's output for ``moment`` is written: a schedule
        moves on only then, so output interrupted while being written (Ctrl-C
        inside a writer) is written again after a resume."""

    def state(self) -> dict:
        """JSON-safe schedule state, saved with every checkpoint."""
        return {}

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state` (from a checkpoint)."""

    def __or__(self, other: "Trigger") -> "Any":
        return Any(self, other)


class Never(Trigger):
    """Never fires."""

    def __call__(self, moment):
        return False

    def __repr__(self):
        return "Never()"


class EveryPasses(Trigger):
    """At the end of every ``k``-th pass (N = 0 included unless ``skip_zero``)."""

    def __init__(self, k: int, skip_zero: bool = False):
        if int(k) != k or k < 1:
            raise ValueError(f"EveryPasses needs a positive whole number of passes, got {k!r}")
        self.k = int(k)
        self.skip_zero = bool(skip_zero)

    def __call__(self, moment):
        if not moment.at_pass_end:
            return False
        if moment.pass_number == 0 and self.skip_zero:
            return False
        return moment.pass_number % self.k == 0

    def __repr__(self):
        return f"EveryPasses({self.k}{', skip_zero=True' if self.skip_zero else ''})"


class AtPasses(Trigger):
    """At the end of the listed passes."""

    def __init__(self, passes: Sequence[int]):
        self.passes = frozenset(int(p) for p in passes)

    def __call__(self, moment):
        return moment.at_pass_end and moment.pass_number in self.passes

    def __repr__(self):
        return f"AtPasses({sorted(self.passes)})"


class FinalPass(Trigger):
    """At the end of the pass that ends the current :meth:`Run.run` call."""

    def __call__(self, moment):
        return moment.at_pass_end and moment.pass_number == moment.target_passes

    def __repr__(self):
        return "FinalPass()"


class AtStart(Trigger):
    """At the start of every :meth:`Run.run` call."""

    def __call__(self, moment):
        return moment.kind == "start"

    def __repr__(self):
        return "AtStart()"


class EverySimSeconds(Trigger):
    """Every ``seconds`` of simulated time, in whole steps of ``round(seconds / dt)``,
    from the step the schedule starts at (:meth:`start_at`; unset: the first
    moment it is asked). Fires at ``"start"`` and ``"step"`` moments once its
    step is reached, and asks the loop to stop at that step."""

    def __init__(self, seconds: float, dt: float):
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"EverySimSeconds needs a positive time in seconds, got {seconds!r}")
        self.seconds = float(seconds)
        self.every_steps = max(1, int(round(seconds / dt)))
        self.next = None

    def start_at(self, step: Optional[int]):
        self.next = None if step is None else int(step)

    def __call__(self, moment):
        if moment.at_pass_end:
            # a pass end is also the end of a chunk: its "step" moment came first
            return False
        if self.next is None:
            self.next = moment.step
        return moment.step >= self.next

    def fired(self, moment):
        while self.next <= moment.step:
            self.next += self.every_steps

    def next_step(self, moment):
        return moment.step if self.next is None else self.next

    def state(self):
        return {"next_step": self.next}

    def load_state(self, state):
        self.next = state.get("next_step", self.next)

    def __repr__(self):
        return f"EverySimSeconds({self.seconds:g})"


class EveryWallMinutes(Trigger):
    """When ``minutes`` of wall-clock time have passed since it last fired (or
    since the run started); checked at ``"step"`` moments only, so a pass-end
    writer on the same trigger is never fired twice for one pass."""

    def __init__(self, minutes: float, clock=_time.monotonic):
        if not (isinstance(minutes, (int, float)) and math.isfinite(minutes) and minutes > 0):
            raise ValueError(f"EveryWallMinutes needs a positive number of minutes, got {minutes!r}")
        self.minutes = float(minutes)
        self.clock = clock
        self.last = clock()

    def reset(self):
        """Start counting from now (the run loop does so when it starts, and a
        writer on this trigger when it writes at another moment)."""
        self.last = self.clock()

    def __call__(self, moment):
        if moment.kind != "step":
            return False
        return self.clock() - self.last >= 60.0 * self.minutes

    def fired(self, moment):
        self.reset()

    def __repr__(self):
        return f"EveryWallMinutes({self.minutes:g})"


class Any(Trigger):
    """Fires when any of its triggers fires (each is asked, so each keeps its
    schedule)."""

    def __init__(self, *triggers: Trigger):
        self.triggers = tuple(triggers)

    def __call__(self, moment):
        self.last_results = [t(moment) for t in self.triggers]
        return any(self.last_results)

    def fired(self, moment):
        for t, hit in zip(self.triggers, getattr(self, "last_results", ())):
            if hit:
                t.fired(moment)

    def next_step(self, moment):
        steps = [s for s in (t.next_step(moment) for t in self.triggers) if s is not None]
        return min(steps) if steps else None

    def state(self):
        return {"triggers": [t.state() for t in self.triggers]}

    def load_state(self, state):
        for t, s in zip(self.triggers, state.get("triggers", [])):
            t.load_state(s)

    def __repr__(self):
        return f"Any({', '.join(map(repr, self.triggers))})"
