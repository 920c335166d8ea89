"""The one conversion from a scene to the engine's inputs."""
import numpy as np
import pytest

from bladeseg import config as S
from bladeseg.build.engine_inputs import engine_inputs


@pytest.mark.parametrize("overrides", [[], ["effects.gravity=false", "effects.friction=false"],
                                       ["blade.enabled=false", "effects.wall=false"],
                                       ["contact.kinematic_mass=sphere", "contact.normal_clamp=true"]])
def test_engine_inputs_follow_the_scene(overrides):
    scene = S.preset("tiny").with_overrides(overrides)
    inputs = engine_inputs(scene)
    c, e = scene.contact, scene.effects
    model = inputs.contact
    assert (model.contact_time, model.restitution, model.friction, model.normal_clamp, model.kinematic_mass) == (
        c.contact_time, c.restitution, c.friction, c.normal_clamp, c.kinematic_mass)
    assert (inputs.effects.gravity, inputs.effects.friction, inputs.effects.rotation) == (
        e.gravity, e.friction, e.rotation)
    assert inputs.effects.kinematic == (scene.has_wall or scene.has_blade)
    assert inputs.gravity == (0.0, -scene.gravity, 0.0) and inputs.dt == scene.dt
    kn, gn, mu = model.tables()
    assert np.allclose(kn, c.kn_per_meff, rtol=1e-14, atol=0) and np.allclose(gn, c.gamma_n, rtol=1e-14, atol=0)
    assert np.all(mu == c.friction)
    settling, moving = inputs.engine_kwargs(), inputs.engine_kwargs(blade_moving=True)
    assert settling["blade_velocity"] == (0.0, 0.0, 0.0)
    assert moving["blade_velocity"] == (0.0, 0.0, scene.blade.speed)
    assert moving["kinematic_speed"] == (scene.blade.speed if scene.has_blade else 0.0)
    assert moving["density"] == scene.bed.density and moving["skin"] == scene.numerics.skin
