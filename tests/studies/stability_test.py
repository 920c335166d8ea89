"""The hard-case matrix (bladeseg.studies.stability) in quick mode: every case
is stable within its stated bounds or refused up front naming the key to
change; the refusals of contacts too soft for the blade or the bed's weight;
the energy drift's first order in dt; the report and the command line."""
import json

import pytest

from bladeseg import config as S
from bladeseg.cli import main
from bladeseg.studies import stability as ST
from bladeseg.studies.stability_measure import Limit, Outcome
from bladeseg.studies.stability_report import markdown, outcome_from_dict
from support import tiny_scene

PHYSICS = {"elastic-gas", "periodic-fast", "initial-overlap-20", "f32-10m"}
"""Cases bounded by conservation laws alone (run in f64 and in f32)."""
SLOW = {"dt-tc10", "dt-tc5", "size-ratio-5", "overburden-16.3", "overburden-30", "blade-1ms", "blade-5ms",
        "elastic-gas", "near-zero-gravity", "polydispersity-30"}
"""Over 10 s each in quick mode on 2 shared cores (12-58 s, docs/measurements/2026-12-17-stability.md);
near-zero-gravity settles the shared tiny bed when it runs without the dt cases."""
REFUSED = {name for name, case in ST.CASES.items() if case.expect == "refused"}
STABLE = [name for name in ST.CASES if name not in REFUSED]


def test_the_matrix_has_at_least_twelve_cases_covering_the_hard_cases():
    names = set(ST.CASES)
    assert len(names) >= 12
    for needed in ("dt-tc10", "dt-tc5", "size-ratio-5", "size-ratio-10", "overburden-16.3", "overburden-30",
                   "blade-1ms", "blade-5ms", "elastic-gas", "f32-10m", "periodic-fast", "initial-overlap-20",
                   "near-zero-gravity", "blade-above-bed", "polydispersity-30"):
        assert needed in names


def stable_params():
    def marks(name):
        return ([pytest.mark.physics] if name in PHYSICS else []) + ([pytest.mark.long] if name in SLOW else [])
    return [pytest.param(n, marks=marks(n)) for n in STABLE]


@pytest.mark.parametrize("name", stable_params())
def test_case_stays_within_its_bounds(name):
    out = ST.run_case(name, quick=True)
    assert out.verdict == "stable", out.reason
    limits = out.limits()
    assert limits, "a stable case reports limits"
    for label, limit in limits.items():
        assert limit.bound is not None and limit.measured == limit.measured, label   # bounded, not NaN
        if limit.lower:
            assert limit.measured >= limit.bound, (label, limit)
        else:
            assert limit.measured <= limit.bound, (label, limit)
    assert out.steps > 0 and out.wall_seconds > 0
    if out.overlap is not None and out.overlap.scale == "d_S":
        # every bed case: below the smallest radius (spheres would pass through blade and wall)
        assert out.overlap.measured < 0.5


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_case_is_refused_up_front_naming_the_key(name):
    out = ST.run_case(name, quick=True)
    assert out.verdict == "refused" and out.steps == 0
    assert out.reason.startswith(ST.CASES[name].key), out.reason
    assert ST.as_expected(out)


@pytest.mark.physics
@pytest.mark.slow
def test_energy_drift_is_first_order_in_dt():
    out = ST.run_case("elastic-gas", quick=True)
    drifts, ratios = out.details["drifts"], out.details["ratios"]
    assert ratios == [25, 50, 100]
    # halving dt halves the drift (first order), each below omega dt
    for coarse, fine in zip(drifts, drifts[1:]):
        assert 0.35 < fine / coarse < 0.65
    assert abs(out.details["order"] - 1.0) <= 0.3
    assert all(d <= b for d, b in zip(drifts, out.details["bounds"]))


def test_blade_too_fast_for_soft_contacts_is_refused_and_the_advice_works():
    # tiny: t_c = 4 ms; at 1 m/s a struck sphere is compressed by v_b t_c / pi = 1.27 mm,
    # half the smallest radius is 0.9 mm (measured without this refusal: 0.51 d_S > 0.45 d_S)
    with pytest.raises(ValueError) as err:
        tiny_scene("blade.speed=1.0", "domain.headroom=0.22")
    text = str(err.value).split(": ", 1)[1]
    assert text.startswith("contact.contact_time = 0.004 s is too soft for blade.speed = 1 m/s")
    assert "contact.contact_time <= 0.00282 s" in text
    tiny_scene("blade.speed=1.0", "domain.headroom=0.22", "contact.contact_time=0.00282")


def test_contacts_too_soft_for_the_weight_are_refused_and_the_advice_works():
    # size ratio 5 at t_c = 4 ms: a column on a contact of the smallest spheres compresses it by ~16 mm
    base = ["bed.d_small=1.6e-3", "bed.large_fraction=0.95"]
    with pytest.raises(ValueError) as err:
        tiny_scene(*base, "blade.speed=0.1")
    text = str(err.value).split(": ", 1)[1]
    assert text.startswith("contact.contact_time = 0.004 s is too soft for this bed")
    longest = float(text.split("contact.contact_time <= ")[1].split(" s")[0])
    assert 1.1e-3 < longest < 1.3e-3
    tiny_scene(*base, "blade.speed=0.1", f"contact.contact_time={longest}")
    # a deep bed is refused by the same estimate, the study's deepest case is not
    with pytest.raises(ValueError, match="too soft for this bed"):
        tiny_scene("bed.depth_over_dL=30", "blade.speed=0.1")
    S.preset("h16.3-r2.5")


def test_report_lists_every_case_with_its_limits_and_round_trips_through_json():
    stable = Outcome("a", "what a is", "stable", overlap=Limit(0.2, 0.45, "d_S", "r_min"),
                     checks={"crossings in x": Limit(3.0, 2.0, "", "", lower=True)}, steps=10, wall_seconds=1.5)
    refused = Outcome("b", "what b is", "refused", reason="numerics.tc_over_dt = 4 ...")
    text = markdown([stable, refused])
    assert "| a | 0.2 (<= 0.45) | - | - | 10 | 1.5 | stable |" in text
    assert "| b | - | - | - | 0 | 0.0 | refused |" in text
    assert "crossings in x = 3, bound 2" in text and "refused: numerics.tc_over_dt = 4" in text
    assert "2 cases: 1 stable within their bounds, 1 refused up front, 0 neither" in text
    back = outcome_from_dict(json.loads(json.dumps(stable.to_dict())))
    assert back == stable


def test_limit_and_verdict_can_fail():
    assert not Limit(0.5, 0.45).within and Limit(0.45, 0.45).within
    assert not Limit(1.0, 2.0, lower=True).within and not Limit(float("nan"), 1.0).within
    out = ST.run_case("dt-tc4", quick=True)
    out.verdict = "stable"
    assert not ST.as_expected(out)


def test_command_line_writes_the_report(tmp_path, capsys):
    rc = main(["study", "stability", "--case", "dt-tc4", "--case", "blade-above-bed", "--json",
               "--out", str(tmp_path)])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    assert [c["verdict"] for c in printed["cases"]] == ["refused", "refused"]
    assert printed["cases"][1]["reason"].startswith("blade.height_ratio")
    assert (tmp_path / "stability.md").read_text().startswith("| case |")
    assert json.loads((tmp_path / "stability.json").read_text()) == printed


def test_command_line_refuses_an_unknown_case(capsys):
    assert main(["study", "stability", "--case", "dt-tc3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bladeseg: error: unknown stability case 'dt-tc3'") and err.count("\n") == 1
