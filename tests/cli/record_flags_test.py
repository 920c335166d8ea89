"""The flow-recorder flags of ``bladeseg run`` become ``[record]`` overrides."""
import argparse

import pytest

from bladeseg import config as S
from bladeseg.cli.common import UsageError
from bladeseg.cli.run import parse_passes, record_flags, record_overrides


def parsed(*argv):
    p = argparse.ArgumentParser()
    record_flags(p)
    return p.parse_args(list(argv))


def test_pass_lists_and_ranges():
    assert parse_passes("5", "--x") == [5]
    assert parse_passes("5-7,0,6", "--x") == [0, 5, 6, 7]
    assert parse_passes("none", "--x") == []
    for bad in ("5-3", "a", "1,,2"):
        with pytest.raises(UsageError, match="--x takes pass numbers"):
            parse_passes(bad, "--x")


def test_flags_set_the_record_table():
    args = parsed("--velocity-field-passes", "5-6", "--trajectory-passes", "5", "--layer-passes", "0,10",
                  "--mean-speed", "--displacement")
    scene = S.preset("tiny").with_overrides(record_overrides(args))
    r = scene.record
    assert (r.velocity_field_passes, r.trajectory_passes, r.layer_passes) == ((5, 6), (5,), (0, 10))
    assert r.mean_speed and r.displacement


def test_no_recorders_switches_everything_off_then_flags_add_back():
    scene = S.preset("demo").with_overrides(record_overrides(parsed("--no-recorders", "--layer-passes", "30")))
    r = scene.record
    assert not (r.bump or r.mean_speed or r.displacement or r.velocity_field_passes or r.trajectory_passes)
    assert r.layer_passes == (30,)
