"""The revolving blade (the ``revolving`` effect, the annulus): its path is a
function of the step count, exact after many revolutions, and it moves as a
rigid body (velocity omega x r, spin -omega about y)."""
import numpy as np
import pytest

from bladeseg import config as S
from bladeseg import kinds as K
from bladeseg.build.engine_inputs import engine_inputs
from bladeseg.effects import Effects
from bladeseg.engine import Engine
from bladeseg.motion import BladeAxis, revolve
from bladeseg.particles import ParticleArrays


@pytest.fixture(scope="module")
def blade_and_a_few():
    """The tiny annulus's blade and ten bed spheres above it, in free space (no gravity, no walls)."""
    scene = S.preset("annulus-tiny")
    built = S.build_particles(scene)
    keep = np.flatnonzero(built.kind == K.BLADE)
    above = np.flatnonzero(~built.is_kinematic & (built.position[:, 1] > scene.blade_top + scene.d_max))
    keep = np.concatenate([above[:10], keep])  # bed spheres above the blade's reach
    p = ParticleArrays(built.position[keep], built.radius[keep], built.kind[keep])
    inputs = engine_inputs(scene)
    return scene, p, inputs


def make_engine(scene, p, inputs, speed):
    ch = scene.channel
    return Engine(p, S.build_box(scene), inputs.contact, dt=inputs.dt,
                  effects=Effects(gravity=False, revolving=True), blade_velocity=(0.0, 0.0, speed),
                  blade_axis=BladeAxis(ch.cx, ch.cz, ch.r_mid), kinematic_speed=inputs.kinematic_speed)


def blade_state(e):
    p = e.particles()
    return p, p.kind == K.BLADE


def test_blade_path_is_exact_after_many_revolutions(blade_and_a_few):
    scene, p, inputs = blade_and_a_few
    speed = scene.blade.speed
    e = make_engine(scene, p, inputs, speed)
    ch = scene.channel
    omega = speed / ch.r_mid
    start, blade = blade_state(e)
    # one revolution stepped: the blade is back where it started
    steps = scene.steps_per_pass
    e.step(steps)
    now, _ = blade_state(e)
    turned = revolve(start.position[blade] - [ch.cx, 0, ch.cz], omega * e.time) + [ch.cx, 0, ch.cz]
    np.testing.assert_allclose(now.position[blade], turned, rtol=0, atol=1e-13)
    # a thousand revolutions on: still the anchor turned by omega t, to f64 round-off of the angle
    e.step_count = 1000 * steps
    e.step(1)
    late, _ = blade_state(e)
    turned = revolve(start.position[blade] - [ch.cx, 0, ch.cz], omega * e.time) + [ch.cx, 0, ch.cz]
    np.testing.assert_allclose(late.position[blade], turned, rtol=0, atol=1e-12)
    r0 = np.hypot(*(start.position[blade][:, [0, 2]] - [ch.cx, ch.cz]).T)
    r1 = np.hypot(*(late.position[blade][:, [0, 2]] - [ch.cx, ch.cz]).T)
    np.testing.assert_allclose(r1, r0, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(late.position[blade][:, 1], start.position[blade][:, 1])


def test_blade_moves_as_a_rigid_body(blade_and_a_few):
    scene, p, inputs = blade_and_a_few
    e = make_engine(scene, p, inputs, scene.blade.speed)
    ch = scene.channel
    omega = scene.blade.speed / ch.r_mid
    e.step(7)
    now, blade = blade_state(e)
    d = now.position[blade] - [ch.cx, 0, ch.cz]
    expected = np.stack([-omega * d[:, 2], np.zeros(len(d)), omega * d[:, 0]], axis=1)
    np.testing.assert_allclose(now.velocity[blade], expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(now.angular_velocity[blade], np.tile([0, -omega, 0], (len(d), 1)), rtol=1e-15)
    # the mid-channel speed is blade.speed
    channel_speed = ch.to_channel(now.position[blade], now.velocity[blade])[1][:, 2]
    np.testing.assert_allclose(channel_speed, scene.blade.speed, rtol=1e-12)


def test_a_blade_at_rest_stays_and_starts_where_it_stands(blade_and_a_few):
    scene, p, inputs = blade_and_a_few
    e = make_engine(scene, p, inputs, 0.0)
    e.step(20)
    still, blade = blade_state(e)
    np.testing.assert_array_equal(still.position[blade], p.position[p.kind == K.BLADE])
    e.set_blade_velocity((0.0, 0.0, scene.blade.speed))
    e.step(1)
    moved, _ = blade_state(e)
    ch = scene.channel
    turned = revolve(still.position[blade] - [ch.cx, 0, ch.cz], scene.blade.speed / ch.r_mid * e.dt)
    np.testing.assert_allclose(moved.position[blade], turned + [ch.cx, 0, ch.cz], rtol=0, atol=1e-15)


def test_the_revolving_effect_needs_its_axis(blade_and_a_few):
    scene, p, inputs = blade_and_a_few
    with pytest.raises(ValueError, match="revolving effect needs the blade's axis"):
        Engine(p, S.build_box(scene), inputs.contact, dt=inputs.dt, effects=Effects(gravity=False, revolving=True))
