"""Several steps per launch (kernels/team.py, bladeseg.engine.team): the same
bits as one launch per step, launches that end where a single step would
report, a team that cannot assemble is found out, and the paths where the
team is not used."""
import numpy as np
import pytest

from bladeseg import kinds as K
from bladeseg import runtime
from bladeseg.effects import Effects
from bladeseg.engine import Engine, InvalidStateError
from bladeseg.engine import team as T
from bladeseg.particles import ParticleArrays
from bladeseg.space import Box

from tests.support import SOFT, small_pile

cpu_only = pytest.mark.skipif(runtime.ensure_init().arch != "cpu", reason="the team runs on the CPU only")


def run(steps_per_launch, steps=400, **kw):
    p, box = small_pile()
    e = Engine(p, box, SOFT, steps_per_launch=steps_per_launch, **kw)
    # uneven pieces: launches end at the requested count as well as at rebuilds
    for n in (1, 37, steps - 38):
        e.step(n)
    out = dict(positions=e.positions(), velocities=e.velocities(), spin=e.angular_velocities(),
               steps=e.step_count, rebuilds=e.stats.rebuilds, history=e.contact_history(),
               shared_cpu_launches=e.stats.shared_cpu_launches)
    e.close()
    return out


@cpu_only
@pytest.mark.parametrize("steps_per_launch", [5, 128])
def test_launches_of_many_steps_give_the_bits_of_single_steps(steps_per_launch):
    one, many = run(1), run(steps_per_launch)
    assert one["rebuilds"] > 2, "the comparison must cross rebuilds"
    assert many["steps"] == one["steps"] == 400
    assert many["rebuilds"] == one["rebuilds"]
    for key in ("positions", "velocities", "spin"):
        assert np.array_equal(many[key], one[key]), key
    assert many["history"].keys() == one["history"].keys()
    for pair, beta in one["history"].items():
        assert np.array_equal(many["history"][pair], beta)


@cpu_only
def test_a_shared_cpu_sends_steps_one_per_launch_for_a_while_and_keeps_the_bits():
    """No patience at all: every member's wait counts as long, so each team
    launch ends after as many steps as the long waits that end one, and the
    one-per-launch stretches between them double up to their cap."""
    team = T.team_for("cpu", sleep=False)
    patience = team.patience[None]
    team.patience[None] = -1
    try:
        many = run(128, steps=1200)
    finally:
        team.patience[None] = patience
    one = run(1, steps=1200)
    for key in ("positions", "velocities", "spin"):
        assert np.array_equal(many[key], one[key]), key
    first, most = T.ONE_AT_A_TIME
    # team steps between the stretches of 16, 32, 64, ... steps
    stretches = []
    left, size = 1200, first
    while left > 0:
        left -= T.LONG_WAIT_LIMIT + size
        stretches.append(size)
        size = min(most, 2 * size)
    # (a stretch may end early where a step() call ends: one more, at most)
    assert len(stretches) <= many["shared_cpu_launches"] <= len(stretches) + 1


@cpu_only
def test_a_clean_launch_that_ends_at_a_rebuild_starts_the_doubling_afresh(monkeypatch):
    """Most launches end at a rebuild, not at their count: one without a
    long wait must still reset the one-per-launch stretches, or a few
    hiccups would leave a long run launching a step at a time."""
    import bladeseg.kernels.team as kt
    p, box = small_pile()
    # a thin skin: rebuilds every few steps, well within a launch
    e = Engine(p, box, SOFT, steps_per_launch=128, skin=0.02 * p.radius.min())
    team = e.team
    patience = team.patience[None]
    team.patience[None] = T.SPIN_LIMIT  # no wait counts as long here
    launches = []
    launch = kt.steps

    def recorded(*args):
        # the stretch left by the launch before this one
        launches.append(dict(before=e.one_at_a_time))
        done = launch(*args)
        launches[-1].update(count=args[4], done=done, status=int(e.state.status[None]))
        return done

    monkeypatch.setattr(kt, "steps", recorded)
    e.one_at_a_time = T.ONE_AT_A_TIME[1]  # as after many launches that met long waits
    try:
        e.step(300)
    finally:
        team.patience[None] = patience
    first = launches[0]
    assert first["done"] < first["count"] and first["status"] != 0, "the first launch must end at a rebuild"
    assert len(launches) > 1 and launches[1]["before"] == 0
    assert e.stats.shared_cpu_launches == 0
    e.close()


@cpu_only
def test_fewer_long_waits_than_the_limit_neither_end_a_launch_nor_count():
    """A machine's hiccups stall a member now and then; only a run of long
    waits in one launch means a shared CPU. Patience 0 makes nearly every
    wait long; with a limit out of reach no launch is cut, and the bits
    are those of single steps."""
    team = T.team_for("cpu", sleep=False)
    patience = team.patience[None]
    team.patience[None], team.long_wait_limit[None] = 0, 10 ** 9
    try:
        many = run(128)
    finally:
        team.patience[None], team.long_wait_limit[None] = patience, T.LONG_WAIT_LIMIT
    one = run(1)
    assert many["shared_cpu_launches"] == 0
    for key in ("positions", "velocities", "spin"):
        assert np.array_equal(many[key], one[key]), key


@cpu_only
def test_a_long_wait_in_a_launchs_last_step_counts():
    """A wait is judged at the top of the next step; a launch's last step
    has none, so its long wait is counted after the loop. Patience 0: any
    poll at all is a long wait, and of two members the first to reach a
    barrier polls. One long wait marks a launch here, and a launch of one
    step has only its last step's."""
    p, box = small_pile()
    e = Engine(p, box, SOFT, steps_per_launch=128)
    if e.team is None or e.team.size < 2:
        e.close()
        pytest.skip("needs a team of two or more")
    team = e.team
    patience = team.patience[None]
    team.patience[None], team.long_wait_limit[None] = 0, 1
    try:
        e.step(1)  # one launch of one step
    finally:
        team.patience[None], team.long_wait_limit[None] = patience, T.LONG_WAIT_LIMIT
    assert e.stats.shared_cpu_launches == 1
    assert e.one_at_a_time == T.ONE_AT_A_TIME[0] and e.steps_before_team == T.ONE_AT_A_TIME[0]
    e.close()


@cpu_only
def test_a_launch_ends_at_the_step_that_reports_an_invalid_state():
    """The escape is reported at the same step with one launch for 2000 steps
    as with one launch per step."""
    r = 2e-3
    p = ParticleArrays([[0.01, 0.04, 0.01], [0.03, 0.02, 0.03]], [r, r], [K.SMALL, K.SMALL],
                       [[0, 3.0, 0], [0, 0, 0]])
    messages = []
    for steps_per_launch in (1, 2000):
        e = Engine(p, Box(0.05, 0.05, 0.05), SOFT, effects=Effects(gravity=False, kinematic=False),
                   steps_per_launch=steps_per_launch)
        with pytest.raises(InvalidStateError, match="left the domain") as err:
            e.step(2000)
        messages.append((str(err.value), e.step_count))
        e.close()
    assert messages[0] == messages[1]
    assert 0 < messages[0][1] < 2000


@cpu_only
def test_the_team_assembles_and_a_team_larger_than_the_threads_does_not():
    team = T.team_for("cpu", sleep=False)
    assert team is not None and team.assembled and team.size == T.threads_in_use()
    # one member more than Taichi has threads: a member never starts, the
    # others give up after their polls, and the check says so
    assert not T.ThreadTeam(T.threads_in_use() + 1).assembled


def test_default_launches_stay_short_for_large_engines():
    assert T.default_steps_per_launch(600) == T.STEPS_PER_LAUNCH == 128
    assert T.default_steps_per_launch(14_790) == 128
    assert T.default_steps_per_launch(46_047) == 43
    assert T.default_steps_per_launch(1_000_000) == 2
    assert T.default_steps_per_launch(5_000_000) == 1


def test_no_team_on_gpu_backends_or_with_sleep():
    assert T.team_for("vulkan", sleep=False) is None
    assert T.team_for("cuda", sleep=False) is None
    assert T.team_for("cpu", sleep=True) is None


@pytest.mark.parametrize("bad", [0, -3, 2.5, "8"])
def test_bad_steps_per_launch_is_refused(bad):
    p, box = small_pile()
    with pytest.raises(ValueError, match="steps_per_launch"):
        Engine(p, box, SOFT, steps_per_launch=bad)
