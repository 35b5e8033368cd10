"""The N-cable tension polygon and distribution (wrench.py) against independent references.

Feasibility of a state (s'', s'^2) at a path point: the zonotope rows against
``scipy.optimize.linprog`` (does some tau in the box solve M tau = g - a?) on 10^4 random
probes per robot, away from a thin band around the boundary; three cables through the
zonotope against the rows of bounds.tension_rows; the tension distribution against
SLSQP on the QP itself, within its limits, and continuous along a sampled motion.

Robots (per unit mass): the Hangprinter of ../shared/gcode/config.g (M669 anchors, z up),
four ceiling spools over a square (z down), five spools at mixed heights, eight at the
corners of a box around the mover (the usual eight-cable frame).
"""
from __future__ import annotations

import types

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from cdpr_slice2traj.mtts import wrench
from cdpr_slice2traj.mtts.bounds import tension_rows

HANG = np.array([[0.0, -1.61098, -0.13153], [1.31422, 1.26814, -0.12128],
                 [-1.41573, 0.70761, -0.12182], [0.0, 0.00001, 2.29983]])
SQUARE = np.array([[1.5, 1.5, 0.0], [-1.5, 1.5, 0.0], [-1.5, -1.5, 0.0], [1.5, -1.5, 0.0]])
PENTA = np.array([[2.0 * np.cos(t), 2.0 * np.sin(t), z] for t, z in
                  zip(np.linspace(0, 2 * np.pi, 5, endpoint=False), (0.0, 0.3, -0.2, 0.1, 0.0))])
BOX8 = np.array([[x, y, z] for z in (0.0, 3.0) for x in (-1.5, 1.5) for y in (-1.2, 1.2)])

# (anchors, g_z, tau_min, tau_max, points' box lo, hi)
ROBOTS = {
    "hangprinter-4": (HANG, -9.81, 2.0, 70.0, (-0.4, -0.4, 0.0), (0.4, 0.4, 1.2)),
    "suspended-4": (SQUARE, 9.81, 1.0, 40.0, (-0.6, -0.6, 1.0), (0.6, 0.6, 2.5)),
    "five": (PENTA, 9.81, 1.0, 30.0, (-0.6, -0.6, 1.0), (0.6, 0.6, 2.0)),
    "eight": (BOX8, 9.81, 1.0, 30.0, (-0.6, -0.5, 0.8), (0.6, 0.5, 2.2)),
}


def unit_columns(p, anchors):
    d = p[None, :] - anchors
    return (d / np.linalg.norm(d, axis=1, keepdims=True)).T          # (3, N)


def lp_slack(M, w, lo, hi):
    """Least L1 residual |M tau - w| over the box (0: feasible), by linprog (HiGHS)."""
    n = M.shape[1]
    c = np.concatenate([np.zeros(n), np.ones(6)])
    A_eq = np.hstack([M, np.eye(3), -np.eye(3)])
    r = linprog(c, A_eq=A_eq, b_eq=w, bounds=[(lo, hi)] * n + [(0, None)] * 6, method="highs")
    assert r.status == 0
    return r.fun


def lp_slack_batch(Ms, ws, lo, hi):
    """lp_slack of many (M, w) at once: one block-diagonal LP (its blocks are independent,
    so each block's part of the optimum is that probe's least residual). lo, hi: scalars
    or per cable (N,); hi None: no upper bound."""
    from scipy.sparse import coo_array
    n = Ms[0].shape[1]
    hi = np.inf if hi is None else hi
    blocks = np.concatenate([np.asarray(Ms), np.broadcast_to(np.hstack([np.eye(3), -np.eye(3)]),
                                                             (len(Ms), 3, 6))], axis=2)
    # block b's entry (i, j) at row 3 b + i, column (n + 6) b + j
    b, i, j = np.indices(blocks.shape)
    A_eq = coo_array((blocks.ravel(), ((3 * b + i).ravel(), ((n + 6) * b + j).ravel())),
                     shape=(3 * len(Ms), (n + 6) * len(Ms))).tocsr()
    c = np.tile(np.concatenate([np.zeros(n), np.ones(6)]), len(Ms))
    box = np.column_stack([np.concatenate([np.broadcast_to(lo, (n,)), np.zeros(6)]),
                           np.concatenate([np.broadcast_to(hi, (n,)), np.full(6, np.inf)])])
    bounds = np.tile(box, (len(Ms), 1))
    r = linprog(c, A_eq=A_eq, b_eq=np.concatenate(ws), bounds=bounds, method="highs")
    assert r.status == 0
    x = r.x.reshape(len(Ms), n + 6)
    return x[:, n:].sum(axis=1)


def random_states(rng, box_lo, box_hi, n):
    p = rng.uniform(box_lo, box_hi, size=(n, 3))
    d1 = rng.normal(size=(n, 3))
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = rng.normal(size=(n, 3)) * rng.uniform(0.0, 30.0, size=(n, 1))     # curvature to 30 /m
    return p, d1, d2


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ROBOTS))
def test_polygon_against_linprog(name):
    an, gz, lo, hi, blo, bhi = ROBOTS[name]
    N = len(an)
    rng = np.random.default_rng(13)
    n_pts, per = 500, 20
    p, d1, d2 = random_states(rng, blo, bhi, n_pts)
    A, B, C = wrench.zonotope_rows(p, d1, d2, an, gz, np.full(N, lo), np.full(N, hi))
    assert A.shape == (n_pts, N * (N - 1))
    Ms, ws, rows = [], [], []
    for m in range(n_pts):
        M = unit_columns(p[m], an)
        # probes where the point is interesting: u within what the tensions allow, x to
        # where the curvature alone exceeds them
        u = rng.uniform(-3.0 * hi, 3.0 * hi, per)
        x = rng.uniform(0.0, 2.0 * hi / max(np.linalg.norm(d2[m]), 1.0), per)
        for uq, xq in zip(u, x):
            slack = np.min(C[m] - A[m] * uq - B[m] * xq)
            if abs(slack) < 1e-6 * hi:                  # the boundary band
                continue
            Ms.append(M)
            ws.append(np.array([0.0, 0.0, gz]) - d1[m] * uq - d2[m] * xq)
            rows.append(slack > 0)
    lp = np.concatenate([lp_slack_batch(Ms[a:a + 500], ws[a:a + 500], lo, hi) <= 1e-9
                         for a in range(0, len(Ms), 500)])
    rows = np.array(rows)
    checked, agree, feasible = len(rows), int(np.sum(lp == rows)), int(lp.sum())
    assert checked >= 9900
    assert agree == checked
    assert 0.05 * checked < feasible < 0.95 * checked        # the probes cover both sides


def test_three_cables_same_feasibility_as_tension_rows():
    an = np.array([[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096],
                   [0.1302, 4.3064, 0.0747]])
    rng = np.random.default_rng(3)
    K = 400
    p, d1, d2 = random_states(rng, (-0.5, -0.5, 4.0), (0.5, 0.5, 6.0), K)
    g = types.SimpleNamespace(points_m=p, d1=d1, d2=d2)      # what tension_rows reads
    A3, B3, C3, _ = tension_rows(g, an, 9.81, 2.0, 8.0)
    Az, Bz, Cz = wrench.zonotope_rows(p, d1, d2, an, 9.81, np.full(3, 2.0), np.full(3, 8.0))
    n_agree = n = 0
    for m in range(K):
        u = rng.uniform(-30, 30, 50)
        x = rng.uniform(0, 2, 50)
        s3 = np.min(C3[m][None] - A3[m][None] * u[:, None] - B3[m][None] * x[:, None], axis=1)
        sz = np.min(Cz[m][None] - Az[m][None] * u[:, None] - Bz[m][None] * x[:, None], axis=1)
        ok = (np.abs(s3) > 1e-9) & (np.abs(sz) > 1e-9)
        n += ok.sum()
        n_agree += ((s3 > 0) == (sz > 0))[ok].sum()
    assert n > 0.99 * K * 50 and n_agree == n
    # the same six half-planes up to positive scale: each zonotope row is one tension row
    for m in range(20):
        z = np.stack([Az[m], Bz[m], Cz[m]], axis=1)
        t = np.stack([A3[m], B3[m], C3[m]], axis=1)
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        match = z @ t.T
        assert np.sort(match.max(axis=1)) == pytest.approx(np.ones(6), abs=1e-12)
        assert sorted(np.argmax(match, axis=1)) == list(range(6))


def test_parallel_and_flat_points():
    # two anchors on one line through the point: e_0 = e_1, the pair spans no facet
    an = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    p = np.array([[0.0, 0.0, 2.0]])
    A, B, C = wrench.zonotope_rows(p, np.array([[1.0, 0, 0]]), np.zeros((1, 3)), an, 9.81,
                                   np.full(4, 1.0), np.full(4, 30.0))
    assert np.isinf(C[0, :2]).all() and (A[0, :2] == 0).all()      # pair (0, 1): padded
    for u, x in ((0.0, 0.0), (3.0, 0.0), (-3.0, 0.0), (40.0, 0.0)):
        w = np.array([0.0, 0.0, 9.81]) - np.array([1.0, 0, 0]) * u
        lp = lp_slack(unit_columns(p[0], an), w, 1.0, 30.0) <= 1e-9
        assert lp == bool(np.all(A[0] * u + B[0] * x <= C[0]))
    # a point in the plane of all four anchors: the zonotope is flat, nothing is feasible
    flat = np.array([[0.3, 0.2, 0.0]])
    an2 = np.array([[1.0, 1.0, 0.0], [-1.0, 1.0, 0.0], [-1.0, -1.0, 0.0], [1.0, -1.0, 0.0]])
    _, _, C2 = wrench.zonotope_rows(flat, np.array([[1.0, 0, 0]]), np.zeros((1, 3)), an2, 9.81,
                                    np.full(4, 1.0), np.full(4, 30.0))
    assert C2[0, 0] < 0
    assert wrench.static_margin_npkg(flat, an2, 9.81, 1.0, 30.0)[0] == -np.inf


def test_no_upper_limit_rows_open_on_one_side():
    an, gz = SQUARE, 9.81
    rng = np.random.default_rng(5)
    p, d1, d2 = random_states(rng, (-0.6, -0.6, 1.0), (0.6, 0.6, 2.5), 60)
    A, B, C = wrench.zonotope_rows(p, d1, d2, an, gz, np.full(4, 1.0), np.full(4, np.inf))
    Ms, ws, rows = [], [], []
    for m in range(60):
        M = unit_columns(p[m], an)
        for uq, xq in zip(rng.uniform(-60, 60, 30), rng.uniform(0, 5, 30)):
            slack = np.min(C[m] - A[m] * uq - B[m] * xq)
            if abs(slack) < 1e-6:
                continue
            Ms.append(M)
            ws.append(np.array([0.0, 0.0, gz]) - d1[m] * uq - d2[m] * xq)
            rows.append(slack > 0)
    lp = np.concatenate([lp_slack_batch(Ms[a:a + 500], ws[a:a + 500], 1.0, None) <= 1e-9
                         for a in range(0, len(Ms), 500)])
    assert len(rows) > 1700 and np.array_equal(lp, rows)


def test_static_margin_is_the_distance_to_the_boundary():
    # the ball of radius margin around g lies in Z (linprog on random directions) and no
    # larger one does (it leaves Z along a facet normal)
    an, gz, lo, hi = SQUARE, 9.81, 1.0, 40.0
    p = np.array([[0.2, -0.1, 1.6]])
    m = wrench.static_margin_npkg(p, an, gz, lo, hi)[0]
    M = unit_columns(p[0], an)
    g = np.array([0.0, 0.0, gz])
    assert m > 0
    dirs = np.random.default_rng(0).normal(size=(200, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    assert all(lp_slack(M, g + 0.999 * m * v, lo, hi) <= 1e-9 for v in dirs)
    normals = [np.cross(M[:, i], M[:, j]) for i in range(4) for j in range(i + 1, 4)]
    normals = [s * n / np.linalg.norm(n) for n in normals for s in (1, -1)]
    assert any(lp_slack(M, g + 1.001 * m * n, lo, hi) > 1e-9 for n in normals)


def qp_reference(M, w, lo, hi, target):
    n = M.shape[1]
    # a feasible start (linprog), then SLSQP on the QP
    x0 = linprog(np.zeros(n), A_eq=M, b_eq=w, bounds=[(lo, hi)] * n, method="highs").x
    r = minimize(lambda t: 0.5 * np.sum((t - target) ** 2), x0, jac=lambda t: t - target,
                 constraints=[{"type": "eq", "fun": lambda t: M @ t - w, "jac": lambda t: M}],
                 bounds=[(lo, hi)] * n, method="SLSQP", options={"ftol": 1e-12, "maxiter": 500})
    assert r.success
    return r.x


@pytest.mark.parametrize("name", list(ROBOTS))
def test_distribution_against_slsqp(name):
    an, gz, lo, hi, blo, bhi = ROBOTS[name]
    N = len(an)
    rng = np.random.default_rng(21)
    p, d1, d2 = random_states(rng, blo, bhi, 300)
    acc = d1 * rng.uniform(-4, 4, (300, 1))
    ex = wrench.wrench_excess(p, acc, an, gz, np.full(N, lo), np.full(N, hi))
    keep = ex < -1e-3                                   # strictly feasible states
    assert keep.sum() > 100
    target = np.full(N, 0.25 * (lo + hi))
    tau, res = wrench.distribute(p[keep], acc[keep], an, gz, np.full(N, lo), np.full(N, hi), target)
    assert np.all(res < 1e-9)
    assert np.all(tau >= lo - 1e-12) and np.all(tau <= hi + 1e-12)
    for q in range(0, keep.sum(), 7):
        P = p[keep][q]
        w = np.array([0.0, 0.0, gz]) - acc[keep][q]
        ref = qp_reference(unit_columns(P, an), w, lo, hi, target)
        assert tau[q] == pytest.approx(ref, abs=2e-5)


def test_min_norm_is_infeasible_on_the_hangprinter():
    # the pseudo-inverse solution of M tau = g pulls the ABC lines negative (pushes): the
    # distribution must not be it
    p = np.array([[0.1, 0.05, 0.5]])
    M = unit_columns(p[0], HANG)
    tau_mn = np.linalg.pinv(M) @ np.array([0, 0, -9.81])
    assert tau_mn.min() < 0
    tau, _ = wrench.distribute(p, np.zeros((1, 3)), HANG, -9.81, np.full(4, 2.0),
                               np.full(4, 70.0), np.full(4, 10.0))
    assert tau.min() >= 2.0 and M @ tau[0] == pytest.approx([0, 0, -9.81], abs=1e-9)


@pytest.mark.parametrize("name", ["hangprinter-4", "eight"])
def test_distribution_continuous_along_a_motion(name):
    an, gz, lo, hi, blo, bhi = ROBOTS[name]
    N = len(an)
    # a circle at 1 kHz with speed 0.3 m/s; tensions step by O(dt) between samples
    t = np.arange(0, 2.0, 1e-3)
    c = 0.5 * (np.asarray(blo) + np.asarray(bhi))
    R, om = 0.25, 0.3 / 0.25
    p = c + np.column_stack([R * np.cos(om * t), R * np.sin(om * t), 0.1 * np.sin(2 * om * t)])
    acc = np.column_stack([-R * om ** 2 * np.cos(om * t), -R * om ** 2 * np.sin(om * t),
                           -0.4 * om ** 2 * np.sin(2 * om * t)])
    target = np.full(N, lo + 0.5)          # near the minimum: cables reach it and leave
    tau, res = wrench.distribute(p, acc, an, gz, np.full(N, lo), np.full(N, hi), target)
    assert np.all(res < 1e-9)
    assert np.all(tau >= lo - 1e-12) and np.all(tau <= hi + 1e-12)
    jump = np.abs(np.diff(tau, axis=0)).max()
    assert jump < 0.05                    # N/kg per ms; the tensions themselves are O(10)
    # some cable sits on its limit part of the time and leaves it: the clamp is active
    assert np.any(np.isclose(tau, lo))


def test_four_cable_clamp_equals_the_dual_newton():
    rng = np.random.default_rng(8)
    an, gz, lo, hi, blo, bhi = ROBOTS["suspended-4"]
    p, d1, _ = random_states(rng, blo, bhi, 200)
    acc = d1 * rng.uniform(-5, 5, (200, 1))
    target = np.array([3.0, 12.0, 1.5, 20.0])
    tau4, _ = wrench.distribute(p, acc, an, gz, np.full(4, lo), np.full(4, hi), target)
    # the same QP through the general solver: add a fifth cable with a box of one point
    # (tau_5 = 0 at any geometry) so N > 4 takes the dual Newton path
    an5 = np.vstack([an, [[0.0, 0.0, -5.0]]])
    lo5, hi5 = np.append(np.full(4, lo), 0.0), np.append(np.full(4, hi), 1e-300)
    tau5, res = wrench.distribute(p, acc, an5, gz, lo5, hi5, np.append(target, 0.0))
    ok = res < 1e-9
    assert ok.sum() > 150
    assert tau5[ok, :4] == pytest.approx(tau4[ok], abs=1e-8)


def test_outside_the_polygon_tensions_stay_within_limits():
    an, gz, lo, hi = SQUARE, 9.81, 1.0, 40.0
    p = np.array([[0.0, 0.0, 1.5]] * 3)
    acc = np.array([[0.0, 0.0, 30.0], [200.0, 0.0, 0.0], [0.0, 0.0, 0.0]])   # free fall+, hard
    tau, res = wrench.distribute(p, acc, an, gz, np.full(4, lo), np.full(4, hi), np.full(4, 5.0))
    assert np.all(tau >= lo - 1e-12) and np.all(tau <= hi + 1e-12)
    assert res[0] > 1 and res[1] > 1 and res[2] < 1e-9


def test_tension_excess_three_cables_is_the_unique_tensions_against_the_limits():
    from cdpr_slice2traj.mtts.kinematics import tensions_npkg
    an = np.array([[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096],
                   [0.1302, 4.3064, 0.0747]])
    rng = np.random.default_rng(9)
    p = rng.uniform((-0.5, -0.5, 4.0), (0.5, 0.5, 6.0), size=(500, 3))
    acc = rng.normal(size=(500, 3)) * 4
    ex = wrench.tension_excess(p, acc, an, 9.81, np.full(3, 2.0), np.full(3, 8.0), 6.0)
    tau = tensions_npkg(p, acc, an)
    ref = np.maximum((2.0 - tau) / 6.0, (tau - 8.0) / 6.0).max(axis=1)
    assert np.array_equal(ex, ref)


@pytest.mark.parametrize("name", ["hangprinter-4", "five"])
def test_tension_excess_many_cables_agrees_with_linprog(name):
    an, gz, lo, hi, blo, bhi = ROBOTS[name]
    rng = np.random.default_rng(10)
    p = rng.uniform(blo, bhi, size=(300, 3))
    acc = rng.normal(size=(300, 3)) * 8
    ex = wrench.tension_excess(p, acc, an, gz, np.full(len(an), lo), np.full(len(an), hi),
                              hi - lo)
    keep = np.abs(ex) > 1e-7
    lp = lp_slack_batch([unit_columns(q, an) for q in p[keep]],
                        [np.array([0, 0, gz]) - a for a in acc[keep]], lo, hi) <= 1e-9
    assert np.array_equal(lp, ex[keep] <= 0)
    assert 10 < lp.sum() < len(lp) - 10


def test_tension_excess_holds_each_cable_to_its_own_limits():
    """Per-cable limits (cable 2 the tightest): three cables against their unique
    tensions, four against linprog with each cable's box; the states feasible in the
    envelope of the bands but not in the bands are many, and excess says they are not."""
    from cdpr_slice2traj.mtts.kinematics import tensions_npkg
    rng = np.random.default_rng(11)
    an = ROBOTS["suspended-4"][0][:3] + np.array([0.0, 0.0, 0.1])
    lo3, hi3 = np.array([2.0, 4.0, 2.0]), np.array([8.0, 6.0, 8.0])
    p = rng.uniform((-0.5, -0.5, 1.5), (0.5, 0.5, 2.5), size=(500, 3))
    acc = rng.normal(size=(500, 3)) * 4
    tau = tensions_npkg(p, acc, an)
    ref = np.maximum((lo3 - tau) / 6.0, (tau - hi3) / 6.0).max(axis=1)
    assert np.array_equal(wrench.tension_excess(p, acc, an, 9.81, lo3, hi3, 6.0), ref)
    an, gz, _, _, blo, bhi = ROBOTS["hangprinter-4"]
    lo, hi = np.array([2.0, 2.0, 2.0, 5.0]), np.array([70.0, 70.0, 70.0, 12.0])
    p = rng.uniform(blo, bhi, size=(300, 3))
    acc = rng.normal(size=(300, 3)) * 8
    ex = wrench.tension_excess(p, acc, an, gz, lo, hi, 68.0)
    envelope = wrench.tension_excess(p, acc, an, gz, np.full(4, 2.0), np.full(4, 70.0), 68.0)
    keep = np.abs(ex) > 1e-7
    lp = lp_slack_batch([unit_columns(q, an) for q in p[keep]],
                        [np.array([0, 0, gz]) - a for a in acc[keep]], lo, hi) <= 1e-9
    assert np.array_equal(lp, ex[keep] <= 0)
    assert ((envelope <= 0) & (ex > 0)).sum() > 20


def test_z_up_frame_is_the_mirror_of_z_down():
    # mirroring z (anchors and points) with gravity flipped gives the same static tensions
    an = np.array([[5.0655, -1.9978, -0.0652], [-5.1958, -2.3085, -0.0096],
                   [0.1302, 4.3064, 0.0747], [0.0, 0.0, -1.0]])
    mirror = an * np.array([1, 1, -1])
    p = np.array([[0.1, -0.2, 4.5], [0.3, 0.1, 5.0]])
    t = (np.full(4, 1.0), np.full(4, 20.0), np.full(4, 5.0))
    down, _ = wrench.distribute(p, np.zeros_like(p), an, 9.81, *t)
    up, _ = wrench.distribute(p * np.array([1, 1, -1]), np.zeros_like(p), mirror, -9.81, *t)
    assert up == pytest.approx(down, abs=1e-10)


def test_nearly_parallel_pair_keeps_the_slabs_valid():
    # anchors 0 and 1 nearly on one line through the point (|e0 x e1| ~ 1e-8): every row
    # must still hold on states linprog finds feasible
    an = np.array([[0.0, 0.0, 0.0], [1e-8, 0.0, -1.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0],
                   [-2.0, -1.0, 0.0]])
    p = np.array([[0.0, 0.0, 2.0]])
    rng = np.random.default_rng(4)
    d1 = np.array([[0.6, 0.8, 0.0]])
    A, B, C = wrench.zonotope_rows(p, d1, np.zeros((1, 3)), an, 9.81, np.full(5, 1.0),
                                   np.full(5, 30.0))
    M = unit_columns(p[0], an)
    for u in rng.uniform(-30, 30, 200):
        slack = np.min(C[0] - A[0] * u)
        if abs(slack) < 1e-6:
            continue
        w = np.array([0.0, 0.0, 9.81]) - d1[0] * u
        assert (lp_slack(M, w, 1.0, 30.0) <= 1e-9) == (slack > 0)
