"""Issue 11: the tangential jerk of the written samples holds the limit to 0.5 %, read as
docs/model.md defines it (stride h = max(1, round(0.002 rate)), test_sampled_jerk.py's
team_reading), at 500, 1000 and 2000 Hz.

The cases are subpaths of the shared screw.gcode print (placed as
tests/test_e2e_shared_gcode.py places it, its first 12000 lines), as PATHSPLIT gave them:
arcs that start with three steps of about 5 um (a G-code arc's first segments), at the
print's feedrate caps. The planner used to write them 12 % and 8 % over the limit (56.3
and 54.1 m/s^3 for 50): JCON left kinks up to 5 % over its own reading, and the planner's
reading of the samples allowed another 5 %. The paper path and the helix of
test_limits_tension.py are read too.
"""
from __future__ import annotations

import numpy as np
import pytest

from cdpr_slice2traj.mtts.pathsplit import Subpaths
from cdpr_slice2traj.mtts.planner import plan_subpaths
from cdpr_slice2traj.output.assemble import subpath_samples
from test_sampled_jerk import LAVAL, as_written, team_reading

JMAX = LAVAL["tangential_jerk_mps3"]

SCREW_681 = np.array([(0.02062314863213095, 0.05732937429485096, 4.9997),
 (0.020618133036603505, 0.05732961394133872, 4.9997),
 (0.020613276341418976, 0.05733088914360448, 4.9997),
 (0.0206087899731235, 0.05733314438825892, 4.9997),
 (0.020434560243653452, 0.05744489610822032, 4.9997),
 (0.020077438553505463, 0.05768353003275965, 4.9997),
 (0.019729521960415074, 0.05793539526610397, 4.9997),
 (0.019391300319017826, 0.0582001369808916, 4.9997),
 (0.019063257074736942, 0.05847737676203547, 4.9997),
 (0.01874504612667368, 0.05876593649112927, 4.9997),
 (0.018436316506497852, 0.05906461850657061, 4.9997),
 (0.017956809748504565, 0.05954374560759003, 4.9997),
 (0.017477302990511277, 0.060022872708609454, 4.9997)])
SCREW_681_EXACT = np.array([True, True, True, True, True, True, True, True, True, True, True, False, True])

SCREW_13671 = np.array([(0.01710191115322717, 0.07283205340545412, 4.988),
 (0.017102077666656845, 0.07283759463226101, 4.988),
 (0.017103382172616057, 0.07284298269178649, 4.988),
 (0.01710576870589366, 0.07284798642840654, 4.988),
 (0.017169666450588126, 0.07295249039690438, 4.988),
 (0.017356547454712868, 0.07324543848791587, 4.988),
 (0.01755445553258285, 0.0735310527145289, 4.988),
 (0.01776310930188144, 0.07380892648039522, 4.988),
 (0.0179821967649187, 0.07407864363285388, 4.988),
 (0.01821140939072718, 0.0743398243414352, 4.988),
 (0.018450404390747226, 0.0745920774164791, 4.988),
 (0.018694302990511287, 0.07483987270860945, 4.988),
 (0.019275802990511282, 0.07542137270860945, 4.988),
 (0.019857302990511277, 0.07600287270860945, 4.988)])
SCREW_13671_EXACT = np.array([True, True, True, True, True, True, True, True, True, True, True, True, False, True])

CASES = {"screw subpath 681, 20 mm/s": (SCREW_681, SCREW_681_EXACT, 0.02),
         "screw subpath 13671, 30 mm/s": (SCREW_13671, SCREW_13671_EXACT, 0.03)}


def one_subpath(points, exact, cap):
    n = len(points)
    return Subpaths(np.ascontiguousarray(points, float), np.array([0, n], np.int64),
                    np.zeros(1, np.int8), np.zeros(1, np.int64), np.zeros(n),
                    np.arange(1, n + 1, dtype=np.int64), np.full(n, cap), np.asarray(exact, bool))


def written_jerk(plan, anchors, rate_hz):
    """The worst docs/model.md reading of the plan's samples at rate_hz as the writers make
    them (each subpath from a whole sample, at rest before and after), read back from
    their 9-decimal lengths."""
    pos = [subpath_samples(plan, j, rate_hz)[1] for j in range(plan.sub.n)]
    h = max(1, round(0.002 * rate_hz))
    P = np.concatenate([np.repeat(pos[0][:1], 4 * h, 0)] + pos
                       + [np.repeat(plan.sub.points_m[-1][None], 4 * h + 1, 0)])
    return team_reading(as_written(P, anchors), 1.0 / rate_hz).max()


@pytest.mark.parametrize("rate", [500.0, 1000.0, 2000.0])
@pytest.mark.parametrize("name", sorted(CASES))
def test_screw_arcs_keep_the_jerk_limit(helpers, name, rate):
    points, exact, cap = CASES[name]
    cfg = helpers.make_config(LAVAL)
    plan = plan_subpaths(one_subpath(points, exact, cap), cfg, quantum_s=1.0 / rate)
    worst = written_jerk(plan, cfg.anchors(), rate)
    assert worst <= 1.005 * JMAX, (name, rate, worst)
    # and not by crawling: the arc at its cap, with S-curve ends, takes well under 1 s
    assert float(plan.duration_s.sum()) < 0.5
