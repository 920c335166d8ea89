"""Triggers: when each fires, what it keeps across a checkpoint."""
import pytest

from bladeseg.sim.triggers import (AtPasses, AtStart, Any, EveryPasses, EverySimSeconds, EveryWallMinutes,
                                   FinalPass, Moment, Never)


def at(kind, step=0, n=0, target=5, dt=1e-3):
    return Moment(kind, step, step * dt, n, target, dt)


def test_pass_triggers_fire_only_at_pass_ends():
    every2 = EveryPasses(2)
    assert [n for n in range(7) if every2(at("pass", n=n))] == [0, 2, 4, 6]
    assert [n for n in range(5) if EveryPasses(2, skip_zero=True)(at("pass", n=n))] == [2, 4]
    assert not every2(at("step", n=2))
    assert [n for n in range(6) if AtPasses([0, 3])(at("pass", n=n))] == [0, 3]
    assert [n for n in range(7) if FinalPass()(at("pass", n=n, target=4))] == [4]
    assert AtStart()(at("start")) and not AtStart()(at("pass"))
    assert not Never()(at("pass"))
    with pytest.raises(ValueError, match="positive whole number"):
        EveryPasses(0)


def test_every_sim_seconds_moves_on_only_once_written_and_survives_a_checkpoint():
    t = EverySimSeconds(0.05, dt=2e-4)  # 250 steps
    assert t.every_steps == 250
    t.start_at(1000)
    assert t.next_step(at("step", 1000)) == 1000
    assert t(at("start", 1000))
    assert t(at("start", 1000))  # not written yet: still due
    t.fired(at("start", 1000))
    assert not t(at("step", 1100)) and t.next_step(at("step", 1100)) == 1250
    assert not t(at("pass", 1250))  # pass ends follow the chunk's own step moment
    assert t(at("step", 1250))
    t.fired(at("step", 1250))
    saved = t.state()
    again = EverySimSeconds(0.05, dt=2e-4)
    again.load_state(saved)
    assert again.next_step(at("step", 1300)) == 1500
    with pytest.raises(ValueError, match="positive time"):
        EverySimSeconds(0.0, dt=1e-3)


def test_every_wall_minutes_counts_from_its_last_firing():
    now = [0.0]
    t = EveryWallMinutes(1.0, clock=lambda: now[0])
    now[0] = 59.0
    assert not t(at("step"))
    now[0] = 61.0
    assert t(at("step")) and not t(at("pass"))
    t.fired(at("step"))
    assert not t(at("step"))
    now[0] = 122.0
    assert t(at("step"))


def test_any_fires_when_one_fires_and_advances_only_those():
    sim = EverySimSeconds(1.0, dt=0.5)  # 2 steps
    sim.start_at(0)
    both = Any(EveryPasses(3), sim)
    m = at("step", step=0)
    assert both(m)
    both.fired(m)
    assert sim.next == 2
    assert both.next_step(at("step", 1)) == 2
    assert both(at("pass", step=1, n=3))
    state = both.state()
    assert state["triggers"][1] == {"next_step": 2}
    assert repr(both) == "Any(EveryPasses(3), EverySimSeconds(1))"
