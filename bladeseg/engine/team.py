"""The CPU thread team that runs several steps per kernel launch
(kernels/team.py): its size, its few fields, and the check that it
assembles. One per process, made on first use: it holds no particle data.
"""
from __future__ import annotations

import os

import taichi as ti

__all__ = ["ThreadTeam", "team_for", "step_in_launches", "default_steps_per_launch"]

STEPS_PER_LAUNCH = 128
"""Most steps per launch by default on the CPU: the launch and the pool's
wake-ups are then a fraction of a percent of a step's time."""

PARTICLE_STEPS_PER_LAUNCH = 2_000_000
"""Fewer steps per launch for larger engines (:func:`default_steps_per_launch`):
Ctrl-C, a signal or a trigger waits for the launch to end, about half a
second at this many particle-steps; a large engine's step is long enough
for the launch to cost nothing."""

SPIN_LIMIT = 2_000_000_000
"""Polls before a member gives up waiting (minutes; a safety net, never
reached by a team that assembled)."""

ASSEMBLY_POLLS = 20_000_000
"""Polls the assembly check allows (about a second)."""

PATIENCE = 100_000
"""Polls (about 1.5 ms at the 68 million polls a second measured here) past
which a wait at a barrier is long: a member descheduled for its time slice
holds the others spinning, which a one-step launch (whose waiting threads
sleep) does not. A member waits far less when its CPU is its own (the
difference between two halves' work, 35-280 us per step on the paper
scene); enough long waits in a launch (``LONG_WAIT_LIMIT``) mean its CPU
is shared with other work."""

LONG_WAIT_LIMIT = 3
"""Long waits in one launch that end it and count it as having met a shared
CPU. On 2 idle cores of a virtual machine, waits of more than 1.5 ms (the
patience) came 5-9 times in 1500 steps of the paper scene, of more than
6 ms 3-4 times, of more than 24 ms 0-1 times (docs/performance.md): the
host's hiccups, which no fallback avoids. A CPU shared with other work
holds a member for a time slice in most steps, so a few waits find it."""

ONE_AT_A_TIME = (16, 1024)
"""Steps launched one at a time after a launch that met a shared CPU, before
the team is tried again: the first number after a launch that ran clean,
doubled after each launch that met a long wait again, up to the second. A
lone hiccup of the machine costs 16 steps of the slower launches; a CPU
shared for good soon costs a team launch every thousand steps."""


@ti.data_oriented
class ThreadTeam:
    """``size`` members, one per CPU thread Taichi will run, at most one per
    CPU this process may use (a member waiting for a partner without a CPU
    of its own would only burn its time slice)."""

    def __init__(self, size: int):
        self.size = int(size)
        self.arrived = ti.field(ti.i32, shape=())
        self.zero = ti.field(ti.i32, shape=())
        self.failed = ti.field(ti.i32, shape=())
        self.done = ti.field(ti.i32, shape=())
        self.stop_after = ti.field(ti.i32, shape=())
        self.long_waits = ti.field(ti.i32, shape=())
        self.long_wait_limit = ti.field(ti.i32, shape=())
        self.patience = ti.field(ti.i32, shape=())
        self.spin_limit = ti.field(ti.i32, shape=())
        self.patience[None] = PATIENCE
        self.long_wait_limit[None] = LONG_WAIT_LIMIT
        self.assembled = self._check()
        self.spin_limit[None] = SPIN_LIMIT

    def _check(self) -> bool:
        from bladeseg.kernels.team import assemble
        self.spin_limit[None] = ASSEMBLY_POLLS
        return bool(assemble(self))


_team: ThreadTeam | None = None


def threads_in_use() -> int:
    """The CPU threads Taichi's loops run on, capped at this process's CPUs."""
    configured = int(ti.lang.impl.current_cfg().cpu_max_num_threads)
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity call on this platform
        cpus = os.cpu_count() or 1
    return max(1, min(configured, cpus))


def default_steps_per_launch(n: int) -> int:
    """``STEPS_PER_LAUNCH``, or fewer for an engine of ``n`` particles so that
    a launch stays under ``PARTICLE_STEPS_PER_LAUNCH`` (1 from 2 million up)."""
    return max(1, min(STEPS_PER_LAUNCH, PARTICLE_STEPS_PER_LAUNCH // max(1, int(n))))


def team_for(arch: str, sleep: bool) -> ThreadTeam | None:
    """This process's team, or None where steps go one per launch: GPU
    backends, the sleep effect (its arguments change every step, from the
    host), or a team that did not assemble."""
    global _team
    if arch != "cpu" or sleep:
        return None
    if _team is None:
        _team = ThreadTeam(threads_in_use())
    return _team if _team.assembled else None


def step_in_launches(engine, n: int, one_step):
    """``engine.step(n)`` with up to ``engine.steps_per_launch`` steps per
    launch: each launch stops after a step that reports, and the engine acts
    on its status word as after a single step. After a launch that found a
    member's CPU shared, some steps (``ONE_AT_A_TIME``) go through
    ``one_step``, the engine's one-launch-per-step loop, first."""
    from bladeseg.kernels.team import steps
    s, team = engine.state, engine.team
    while n > 0:
        if engine.steps_before_team > 0:
            m = min(n, engine.steps_before_team)
            one_step(m)
            engine.steps_before_team -= m
            n -= m
            continue
        stale = int(engine.stale_pairs)
        engine.stale_pairs = False
        count = min(n, engine.steps_per_launch)
        done = int(steps(s, engine.rows, team, engine.step_count, count, stale))
        if team.failed[None]:
            raise RuntimeError(
                f"step {engine.step_count + done}: a member of the CPU thread team stopped "
                f"waiting for the others, and the state is no longer usable; run with "
                f"steps_per_launch=1 or one thread")
        engine.step_count += done
        engine.stats.steps += done
        n -= done
        status = int(s.status[None])
        if int(team.long_waits[None]) >= int(team.long_wait_limit[None]):
            # members waited long in this launch (kernels/team.py), which ended there
            # or at a status word
            engine.stats.shared_cpu_launches += 1
            first, most = ONE_AT_A_TIME
            engine.one_at_a_time = min(most, 2 * engine.one_at_a_time) if engine.one_at_a_time else first
            engine.steps_before_team = engine.one_at_a_time
        else:
            # a clean launch, whether it ended at its count or at a rebuild (most do:
            # rebuilds come every hundred steps or so), starts the doubling afresh
            engine.one_at_a_time = 0
        engine.act_on(status)
