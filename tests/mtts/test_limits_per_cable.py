"""Per-cable tension limits: the planner's own check (kernel_args.Physics, verify,
safety_net) holds each cable to its own band, as the rows (wrench.py) do.

On configs/hangprinter-4.yaml with the ceiling cable D limited to 12.8 N (the others 2 to
70 N), a vertical move up and down is planned and read back at every written sample with the analytic
acceleration of the time law (output.assemble.chunk_samples), judged by a closed form
independent of the planner (analytic.band_excess4: the least widening of the bands that
makes the state feasible). The envelope of the bands (2 to 70 N for every cable) is what
the check held the cables to before; the move planned under it loads D above its band,
and the check built from the envelope passes those samples, the per-cable one does not.
"""
from __future__ import annotations

import numpy as np
import pytest

from analytic import band_excess4
from cdpr_slice2traj import pipeline
from cdpr_slice2traj.config import load_config_text
from cdpr_slice2traj.mtts.jcon import JCON_TOL
from cdpr_slice2traj.mtts.kernel_args import Steps, geom_of, physics_of
from cdpr_slice2traj.mtts.safety_net import checked
from cdpr_slice2traj.output.assemble import chunk_samples

RATE = 1000.0
TOL_NPKG = 1e-4
D_MAX_N = 12.8


def config(helpers, d_max_n: float | None):
    text = (helpers.ROOT / "configs" / "hangprinter-4.yaml").read_text()
    if d_max_n is not None:
        text = text.replace("  tension_target_n: 10.0\n", "  tension_target_n: 10.0\n"
                            f"  cable_tension_max_n: [70.0, 70.0, 70.0, {d_max_n}]\n")
    return load_config_text(text)


def up_and_down(n=201):
    """0.2 m straight up from z = 0.2 m and back (two rest-to-rest subpaths): starting
    up and stopping at the bottom D carries the weight and the acceleration, 13.4 N at
    2 m/s^2 (11.3 N at rest)."""
    z = np.concatenate([np.linspace(0.2, 0.4, n), np.linspace(0.4, 0.2, n)[1:]])
    return np.column_stack([np.zeros_like(z), np.full_like(z, -0.1), z])


def planned(cfg):
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(up_and_down()), cfg, rate_hz=RATE)
    pos, acc = zip(*[chunk_samples(p, RATE)[1:4:2] for p in job.plans])
    pos, acc = np.concatenate(pos), np.concatenate(acc)
    tau = np.concatenate([b.tension_n for b in pipeline.iter_samples(job)]) / cfg.robot.mass_kg
    # the written samples are these and the final one at rest
    return job, pos, acc, tau[:len(pos)]


@pytest.fixture(scope="module")
def tight(helpers):
    cfg = config(helpers, D_MAX_N)
    return (cfg, *planned(cfg))


@pytest.fixture(scope="module")
def loose(helpers):
    cfg = config(helpers, None)
    return (cfg, *planned(cfg))


def test_the_tight_cable_is_held_to_its_own_band(tight):
    cfg, job, p, acc, tau = tight
    lo, hi = cfg.cable_tension_bounds_npkg()
    assert hi[3] == D_MAX_N and hi[0] == 70.0
    ex = band_excess4(p, acc, cfg.anchors(), cfg.gravity_z_mps2, lo, hi)
    assert ex.max() <= TOL_NPKG, ex.max()
    # the tension columns: each cable in its band and Newton's law with the analytic
    # acceleration; cable D's band binds (the plan is limited by it)
    assert np.all(tau >= lo - 1e-9) and np.all(tau <= hi + 1e-9)
    d = p[:, None, :] - cfg.anchors()[None]
    w = np.einsum("kn,kni->ki", tau, d / np.linalg.norm(d, axis=2, keepdims=True))
    resid = np.linalg.norm(w - (np.array([0.0, 0.0, cfg.gravity_z_mps2]) - acc), axis=1)
    assert resid.max() <= TOL_NPKG, resid.max()
    assert tau[:, 3].max() > D_MAX_N - 0.05


def test_the_envelope_would_pass_what_the_band_forbids(helpers, loose, tight):
    """The move planned under the envelope loads D beyond 12.8 N; the planner's check
    with the per-cable Physics finds those samples (and only where the closed form says
    D's band is exceeded), the check with the envelope's Physics none."""
    cfg_t = tight[0]
    cfg, job, p, acc, _ = loose
    lo, hi = cfg_t.cable_tension_bounds_npkg()
    ex = band_excess4(p, acc, cfg.anchors(), cfg.gravity_z_mps2, lo, hi)
    assert ex.max() > 0.3, ex.max()
    plan = job.plans[0]
    steps = Steps(1.0 / RATE, 1.0 / RATE, JCON_TOL, 3)
    own = physics_of(cfg_t, 1e-3)
    envelope = own._replace(tau_min=np.full(4, lo.min()), tau_max=np.full(4, hi.max()))
    t, s, v = plan.law(0)
    a, b = int(plan.sub.offsets[0]), int(plan.sub.offsets[1])
    bad_own = checked(geom_of(plan.geom), own, steps, a, b, s, v, t)[3]
    bad_env = checked(geom_of(plan.geom), envelope, steps, a, b, s, v, t)[3]
    assert len(bad_env) == 0 and len(bad_own) > 100
    # the samples the check flags are where the closed form finds the band exceeded
    n0 = int(round(plan.duration_s[0] * RATE))
    over = ex[:n0] > 1e-3
    assert len(bad_own) >= over.sum() > 100


def test_a_band_too_tight_to_hold_the_mover_is_named(helpers):
    """D at most 11 N cannot hold the mover at rest on the move (11.3 N and more): the
    planner's workspace error names cable 4 at its own maximum, not the envelope's."""
    from cdpr_slice2traj.errors import WorkspaceError
    cfg = config(helpers, 11.0)
    with pytest.raises(WorkspaceError) as exc:
        pipeline.plan_toolpaths(pipeline.toolpaths_from_points(up_and_down()), cfg, rate_hz=RATE)
    msg = str(exc.value)
    assert "no tensions within the limits hold the mover at rest" in msg, msg
    assert "cable 4 at its maximum, 11.000 N, 2..11 N/kg" in msg, msg
