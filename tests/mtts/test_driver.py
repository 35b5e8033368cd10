"""The one driver (mtts/driver.py) against reference digests of its time laws, bit for bit.

tests/mtts/data/driver_digests.json holds the sha256 of ``prof_t, prof_s, prof_v,
prof_off, duration_s`` of every plan of each case (tests/mtts/driver_reference.py makes
them and says how). Recording the stage curves (``keep_stages=True``) must not change a
bit of the laws, and a case whose planner check finds excesses exercises the repair loop
and the safety net.

After a deliberate change of the planner's output, make the digests again (minutes; the
whole vase print about 3) and commit them with the change that caused them::

    PYTHONPATH=src python tests/mtts/driver_reference.py
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

import driver_reference as ref

DIGESTS = json.loads(ref.DIGESTS.read_text())
PATHS = sorted(ref.short_paths())


def _laws(plan):
    return (plan.prof_t, plan.prof_s, plan.prof_v, plan.prof_off, plan.duration_s)


def assert_same_laws(p, q):
    for x, y in zip(_laws(p), _laws(q)):
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes()


@pytest.mark.parametrize("name", PATHS)
def test_short_paths_match_the_reference(name):
    plan = ref.plan_path(name)
    assert ref.law_digest([plan]) == DIGESTS["paths"][name]["sha256"]


@pytest.mark.parametrize("name", PATHS)
def test_recording_the_stages_changes_no_bit(name):
    fast = ref.plan_path(name)
    staged = ref.plan_path(name, keep_stages=True)
    assert fast.stages == [] and len(staged.stages) == staged.sub.n
    assert_same_laws(fast, staged)
    # the recorded AREST curve is a motion from rest to rest over the subpath
    for j, st in enumerate(staged.stages):
        s, v = st["arest"]
        L = staged.geom.s_m[staged.geom.offsets[j + 1] - 1]
        assert s[0] == 0.0 and abs(s[-1] - L) < 1e-9 and v[0] == 0.0 and v[-1] == 0.0
        assert np.all(np.diff(s) >= 0.0)


def test_a_repair_and_the_safety_net_match_the_reference():
    plan = ref.plan_repair()
    want = DIGESTS["paths"]["repair"]
    assert plan.repaired > 0 and plan.repaired == want["repaired"]
    assert plan.fallbacks == want["fallbacks"] > 0
    assert ref.law_digest([plan]) == want["sha256"]
    staged = ref.plan_repair(keep_stages=True)
    assert staged.repaired == plan.repaired
    assert_same_laws(plan, staged)


def test_the_repair_loop_slows_the_subpaths_it_repairs():
    """With the check's slack below zero every subpath near a limit is repaired: never
    faster than the plan without repairs, and no repair at all when none is allowed."""
    plain = ref.plan_path("paper_path")
    repaired = ref.plan_repair()
    assert plain.repaired == 0
    assert np.all(repaired.duration_s >= plain.duration_s)
    assert repaired.duration_s.sum() > plain.duration_s.sum()
    none = ref.plan_path("paper_path", check=ref.REPAIR_CHECK, repair_rounds=0)
    assert none.repaired == 0


@pytest.mark.slow
def test_paper_csv_through_the_pipeline_matches_the_reference():
    assert ref.law_digest(ref.plan_paper_csv()) == DIGESTS["paper_csv"]["sha256"]


# the whole prints take minutes (the vase alone about 3): asked for, not run by default
WHOLE_PRINTS_ENV = "CDPR_WHOLE_PRINTS"


def _gcode_cases():
    if ref.shared_gcode_dir() is None:
        return [pytest.param(None, None, marks=pytest.mark.skip(reason="no shared G-code"))]
    out = []
    for name, parts in sorted(DIGESTS["gcode"].items()):
        for part in sorted(parts):
            marks = [] if (ref.shared_gcode_dir() / name).is_file() else \
                [pytest.mark.skip(reason=f"{name} absent from {ref.shared_gcode_dir()}")]
            if part == "whole" and not os.environ.get(WHOLE_PRINTS_ENV):
                marks.append(pytest.mark.skip(reason=f"whole print: minutes; set {WHOLE_PRINTS_ENV}=1"))
            out.append(pytest.param(name, part, id=f"{name}-{part}", marks=marks))
    return out


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("name, part", _gcode_cases())
def test_shared_prints_match_the_reference(name, part):
    want = DIGESTS["gcode"][name][part]
    plans = ref.plan_gcode(name, part == "whole")
    assert sum(p.repaired for p in plans) == want["repaired"]
    assert sum(p.fallbacks for p in plans) == want["fallbacks"]
    assert ref.law_digest(plans) == want["sha256"]


def test_a_repair_the_check_finds_on_its_own_matches_the_reference():
    """The long path's planner check finds an excess at the usual slack."""
    want = DIGESTS["long_path"]
    plans = ref.plan_long_path()
    assert sum(p.repaired for p in plans) == want["repaired"] > 0
    assert ref.law_digest(plans) == want["sha256"]
    staged = ref.plan_long_path(keep_stages=True)
    assert len(staged) == len(plans)
    for p, q in zip(plans, staged):
        assert_same_laws(p, q)
        assert q.repaired == p.repaired and len(q.stages) == q.sub.n
