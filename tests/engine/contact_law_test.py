"""The contact law as the kernels apply it per kind pair: each pair's
collision lasts its own t_c and restitutes its own epsilon."""
import pytest

from bladeseg import kinds as K
from bladeseg.contact import ContactModel
from bladeseg.studies.validate_impacts import duration_tolerance, measure_impacts, restitution_tolerance


@pytest.mark.physics
def test_each_kind_pair_collides_with_its_own_contact_time_and_restitution():
    """Four pairs in one engine, each with other t_c and eps: small-small,
    small-large, large-large and small on a frozen wall sphere. A kernel that
    read another pair's entry (or the diagonal) would give another duration.
    Reference: the analytic collision (duration t_c, restitution eps);
    tolerances: the first-order errors derived in validate_impacts, at each
    pair's own dt/t_c."""
    model = ContactModel(0.5e-3, 0.8, friction=0.0)
    setting = {("small", "small"): (0.5e-3, 0.8), ("small", "large"): (1.0e-3, 0.5),
               ("large", "large"): (0.7e-3, 0.9), ("small", "wall"): (0.8e-3, 0.6)}
    for pair, (tc, eps) in setting.items():
        model.contact_time_of[pair] = tc
        model.restitution_of[pair] = eps
    dt = 0.5e-3 / 50
    r_small, r_large, r_wall = 2e-3, 4e-3, 1.1e-3
    radius = {"small": r_small, "large": r_large, "wall": r_wall}
    pairs = [(radius[a], radius[b], K.code(a), K.code(b), 0.37, 0.5) for a, b in setting]
    got = measure_impacts(model, dt, pairs)
    for (pair, (tc, eps)), (duration, restitution) in zip(setting.items(), got):
        assert duration == pytest.approx(1.0, abs=duration_tolerance(eps, dt / tc)), pair
        assert restitution == pytest.approx(eps, rel=restitution_tolerance(eps, dt / tc)), pair
