"""What a run will cost before it starts, and the refusal of hours nobody asked for.

``bladeseg run`` prints one line with the estimate before it creates anything:
passes x wall time per pass at the throughput measured on 2 CPU cores
(:func:`bladeseg.config.resources.estimated_rate`), and the settling on top
unless the settled bed is cached. A run whose estimate exceeds
:data:`CONFIRM_ABOVE_SECONDS` is refused unless the user chose its length
(``--passes N``) or confirmed the scene's own ``run.passes`` (``--yes``):
a preset of the study's deep beds (2.7 h per pass, 10 passes) never starts
a day of work because its name was typed. ``bladeseg resume`` prints the
estimate of the passes left and never refuses: the user started that run.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

__all__ = ["CONFIRM_ABOVE_SECONDS", "RunEstimate", "run_estimate", "settle_seconds", "bed_is_cached",
           "confirmation_refusal"]

CONFIRM_ABOVE_SECONDS = 3600.0
"""A run estimated longer than this (settling included) needs ``--passes N`` or ``--yes``."""


def settle_seconds(scene) -> float:
    """Wall seconds to settle the bed, at most: every particle for the steps up
    to the blade's start (``preparation.blade_start_time``, or
    ``preparation.max_settle_time`` when the blade starts once the bed is at
    rest, which is often sooner) at the measured throughput."""
    from bladeseg.config import estimate_counts
    from bladeseg.config.resources import estimated_rate
    prep = scene.preparation
    end = prep.blade_start_time if prep.start == "time" else prep.max_settle_time
    n = estimate_counts(scene).total
    return end / scene.dt * n / estimated_rate(n)


@dataclass(frozen=True)
class RunEstimate:
    """Wall time of ``passes`` passes of a scene, and of its settling."""
    passes: int
    per_pass: float           # wall seconds per pass
    settle: float             # wall seconds of settling still to do (at most)
    settle_upper_bound: bool  # the blade starts at rest: settling may end sooner
    settled: str = ""         # why there is nothing to settle ("the settled bed is cached"), if so

    @property
    def total(self) -> float:
        return self.passes * self.per_pass + self.settle

    def line(self) -> str:
        """One line: the total and how it is made up."""
        from bladeseg.config.resources import duration
        settle = (self.settled if self.settled else
                  f"settling {'at most ' if self.settle_upper_bound else ''}{duration(self.settle)} of it")
        passes = f"{self.passes} pass{'' if self.passes == 1 else 'es'}"
        return (f"estimated {duration(self.total)} ({passes} x {duration(self.per_pass)} per pass, "
                f"{settle}; at the throughput measured on 2 CPU cores)")


def bed_is_cached(scene) -> bool:
    """Whether the bed cache holds this scene's settled bed (the run will not settle it)."""
    from bladeseg.sim import settle
    return settle.cache_path(scene).exists()


def run_estimate(scene, passes: Optional[int] = None, settled: str = "") -> RunEstimate:
    """The :class:`RunEstimate` of ``passes`` passes of ``scene`` (default its
    ``run.passes``); ``settled``: why nothing is to be settled (the bed is
    cached, the run is resumed), empty when the bed is to be settled."""
    from bladeseg.config import estimate_cost, estimate_counts
    from bladeseg.config.resources import estimated_rate
    per_pass = estimate_cost(scene) / estimated_rate(estimate_counts(scene).total)
    return RunEstimate(scene.run.passes if passes is None else int(passes), per_pass,
                       0.0 if settled else settle_seconds(scene), scene.preparation.start != "time", settled)


def confirmation_refusal(estimate: RunEstimate, passes_given: bool, confirmed: bool) -> Optional[str]:
    """Why a run of ``estimate`` does not start (None: it starts): over
    :data:`CONFIRM_ABOVE_SECONDS` with neither ``--passes`` given nor ``--yes``."""
    if passes_given or confirmed or not estimate.total > CONFIRM_ABOVE_SECONDS:
        return None
    return (f"{estimate.line()}, more than {CONFIRM_ABOVE_SECONDS / 3600:g} h: nothing was started; give "
            f"--passes N to choose how many passes to run, or --yes to run the scene's {estimate.passes} passes "
            f"(run.passes)")
