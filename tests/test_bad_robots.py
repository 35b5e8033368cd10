"""Robots that cannot work, through the CLI: ``plan``, ``check-config`` and ``plot`` refuse
the config with one line naming the key, exit status 2.

What is degenerate for a point mass: M(p) = [e_1 .. e_N] loses rank exactly where p and
every anchor lie in one plane. Anchors on one line (or coinciding) are in a plane with
every p: rank-deficient everywhere, refused when the config is read. Coplanar anchors
(every three-cable robot, the four-post cable-cam) are rank-deficient only in their own
plane: a bed off it on gravity's side is fine (the paper's robot hangs the mover below
its ceiling anchors), a bed in it holds nothing, and anchors in a vertical plane hold
nothing anywhere (off the plane every cable pulls towards it, gravity does not). Beside those: fewer than 3 or more than 8 anchors, a bed where
no point holds the mover at rest, and tension limits that contradict each other.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from cdpr_slice2traj.cli import main

ROOT = Path(__file__).resolve().parents[1]
GCODE = ROOT / "samples" / "cura_part.gcode"
HANG, SUSP, LAVAL = "hangprinter-4", "suspended-4", "laval-3dof"


def variant(tmp_path, name, old, new):
    text = (ROOT / "configs" / f"{name}.yaml").read_text()
    assert old in text, old
    p = tmp_path / "robot.yaml"
    p.write_text(text.replace(old, new, 1))
    return p


def refused(cfg_path, tmp_path) -> list[str]:
    """The one error line of ``plan``, ``check-config`` and ``plot`` (all exit 2, the same
    line)."""
    r = CliRunner()
    lines = []
    for args in (["plan", str(GCODE), "-c", str(cfg_path), "-o", str(tmp_path / "o.csv")],
                 ["check-config", str(cfg_path), str(GCODE)], ["check-config", str(cfg_path)],
                 ["plot", str(GCODE), "-c", str(cfg_path), "-o", str(tmp_path / "figs")]):
        res = r.invoke(main, args)
        assert res.exit_code == 2, (args, res.exit_code, res.output)
        out = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(out) == 1 and out[0].startswith(f"cdpr-plan: error: {cfg_path}"), res.stderr
        lines.append(out[0])
    assert not (tmp_path / "o.csv").exists() and not (tmp_path / "figs").exists()
    assert len(set(lines)) == 1, lines
    return lines[0]


ANCHORS4 = """    - [1.5, 1.5, 0.0]
    - [-1.5, 1.5, 0.0]
    - [-1.5, -1.5, 0.0]
    - [1.5, -1.5, 0.0]
"""
T = "  tension_target_n: 10.0\n"


@pytest.mark.parametrize("name, old, new, words", [
    # geometry
    (SUSP, ANCHORS4, "    - [1.5, 1.5, 0.0]\n    - [-1.5, 1.5, 0.0]\n",
     ["'robot.anchors_m' needs at least 3 anchors, got 2"]),
    (SUSP, ANCHORS4, "".join(f"    - [{x}, {y}, 0.0]\n" for x in (-1, 0, 1) for y in (-1, 0, 1)),
     ["'robot.anchors_m' has 9 anchors", "3 to 8"]),
    (SUSP, ANCHORS4, "".join(f"    - [{x}, 0.0, 0.0]\n" for x in (-1.5, -0.5, 0.5, 1.5)),
     ["'robot.anchors_m'", "on one line"]),
    (SUSP, ANCHORS4, "    - [1.0, 1.0, 0.0]\n" * 4, ["'robot.anchors_m'", "coincide"]),
    # coplanar in a vertical plane: off it every cable pulls towards it, gravity in it
    (SUSP, ANCHORS4, "    - [1.5, 0.0, 0.0]\n    - [-1.5, 0.0, 0.0]\n    - [0.0, 0.0, -1.0]\n"
                     "    - [0.5, 0.0, -1.5]\n",
     ["'robot.anchors_m': the anchors lie in one vertical plane"]),
    # the bed in the anchors' plane: the cables cannot pull out of it
    (SUSP, "origin_m: [-0.14, -0.16, 2.0]", "origin_m: [-0.14, -0.16, 0.0]",
     ["'gcode.bed.origin_m'", "in the plane of the anchors ('robot.anchors_m')"]),
    # no point of the bed holds the mover: too high a minimum on a cable-cam 2 m down, the
    # bed above the anchors, limits that hold it nowhere
    (SUSP, "  tension_min_n: 1.5\n  tension_max_n: 60.0\n  tension_target_n: 6.0",
     "  tension_min_n: 8.0\n  tension_max_n: 60.0\n  tension_target_n: 9.0",
     ["'gcode.bed.origin_m'", "robot z = 2 m", "the workspace is at robot z", "move the bed"]),
    (SUSP, "origin_m: [-0.14, -0.16, 2.0]", "origin_m: [-0.14, -0.16, -1.0]",
     ["'gcode.bed.origin_m'", "with 'robot.frame: z_up' (gravity the other way) the bed would be inside"]),
    (HANG, "  tension_max_n: 70.0\n" + T, "  tension_max_n: 2.5\n  tension_target_n: 2.2\n",
     ["'gcode.bed.origin_m'", "robot z = 0 m"]),
    (LAVAL, "tension_max_npkg: 8.0", "tension_max_npkg: 3.0",
     ["'gcode.bed.origin_m'", "nor any other point", "widen the tension limits"]),
    # contradictory force limits
    (HANG, "  tension_min_n: 2.0\n", "  tension_min_n: 80.0\n",
     ["'limits.tension_min_n' (80 N) is not below 'limits.tension_max_n' (70 N)", "every cable"]),
    (HANG, T, T + "  cable_tension_min_n: [2, 2, 90, 2]\n",
     ["'limits.cable_tension_min_n[2]' (90 N) is not below 'limits.tension_max_n' (70 N)",
      "cable 3"]),
    (HANG, T, T + "  cable_tension_min_n: [2, 2, 9, 2]\n  cable_tension_max_n: [70, 70, 8, 70]\n",
     ["'limits.cable_tension_min_n[2]' (9 N) is not below 'limits.cable_tension_max_n[2]' (8 N)"]),
    (HANG, T, "  tension_target_n: 100.0\n",
     ["'limits.tension_target_n' (100 N) is outside cable 1's limits 2 .. 70 N"]),
    (HANG, T, T + "  cable_tension_max_n: [70, 70, 70, 8]\n",
     ["'limits.tension_target_n' (10 N) is outside cable 4's limits 2 .. 8 N",
      "'limits.cable_tension_max_n[3]'"]),
    (HANG, "  mass_kg: 1.0\n", "  mass_kg: 1.0\n  spool_radius_m: 0.1\n  motor_torque_max_nm: 0.1\n",
     ["'limits.tension_min_n' (2 N) is not below 'robot.motor_torque_max_nm / "
      "robot.spool_radius_m' (1 N)"]),
    (LAVAL, "tension_max_npkg: 8.0", "tension_max_npkg: 1.5",
     ["'limits.tension_min_npkg' (2 N/kg) is not below 'limits.tension_max_npkg' (1.5 N/kg)"]),
    (LAVAL, "tension_max_npkg: 8.0", "tension_max_npkg: 8.0\n  tension_max_n: 8.0",
     ["give 'limits.tension_max_n' or 'limits.tension_max_npkg', not both"]),
], ids=["two anchors", "nine anchors", "collinear", "coincident", "vertical plane",
        "bed in the anchors' plane",
        "minimum too high", "bed above the anchors", "maximum below the weight",
        "held nowhere", "min above max", "per-cable min above max", "per-cable band empty",
        "target above max", "target above a cable's max", "torque max below min",
        "npkg min above max", "N and N/kg"])
def test_refused_naming_the_key(tmp_path, name, old, new, words):
    line = refused(variant(tmp_path, name, old, new), tmp_path)
    for w in words:
        assert w in line, line


def test_coplanar_anchors_with_the_bed_off_their_plane_are_fine(tmp_path):
    """The cable-cam's four anchors are coplanar; its bed 2 m below them plans."""
    res = CliRunner().invoke(main, ["check-config", str(ROOT / "configs" / f"{SUSP}.yaml")])
    assert res.exit_code == 0, res.output
