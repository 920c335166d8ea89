"""The recorder-cost measurement compares runs that differ only in their recorders."""
from bladeseg import config as S
from bladeseg.sim.outputs import flow_recorders, standard_writers
from bladeseg.studies.recorder_cost import RECORDER_NAMES, variant_overrides


def names(which):
    scene = S.preset("demo").with_overrides(variant_overrides(which, 3))
    return scene, [w.name for w in flow_recorders(scene)]


def test_variants_differ_only_in_the_recorders():
    off, none = names("off")
    full, every = names("all")
    demo, some = names("demo")
    assert none == [] and sorted(every) == sorted(RECORDER_NAMES)
    assert set(some) <= set(RECORDER_NAMES) and "bump" in some
    assert full.record.velocity_field_passes == (1, 2, 3) and full.record.trajectory_passes == (1, 2, 3)
    d_off, d_full = off.to_dict(), full.to_dict()
    d_off.pop("record"), d_full.pop("record")
    assert d_off == d_full  # the same scene otherwise
    others = {w.name for w in standard_writers(off)}
    assert others == {w.name for w in standard_writers(full)} - set(RECORDER_NAMES)
