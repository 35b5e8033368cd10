"""The checker on more than three cables: forward kinematics from N lengths, the best
tension margin against scipy's linprog, a planned Hangprinter trajectory passing and its
corruptions failing, z-up gravity and flex compensation."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import sparse
from scipy.optimize import linprog

from cdpr_slice2traj.check.checker import check_arrays, format_report
from cdpr_slice2traj.check.kinematics import forward_kinematics, tension_margins
from cdpr_slice2traj.config import load_config, load_config_text
from cdpr_slice2traj.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
HANG = ROOT / "configs" / "hangprinter-4.yaml"


def box_anchors(n, rng):
    """n anchors around a 3 m room, not coplanar."""
    a = rng.uniform(-1.5, 1.5, (n, 3))
    a[:, 2] = np.where(np.arange(n) % 2, 2.5, -0.2) + rng.uniform(-0.1, 0.1, n)
    return a


@pytest.mark.parametrize("n", range(4, 9))
def test_fk_recovers_the_position_for_n_cables(n):
    rng = np.random.default_rng(n)
    A = box_anchors(n, rng)
    p = rng.uniform(-0.5, 0.5, (3000, 3)) + [0.0, 0.0, 1.0]
    L = np.linalg.norm(p[:, None] - A[None], axis=2)
    for down in (1.0, -1.0):
        q, resid = forward_kinematics(L, A, down)
        assert np.abs(q - p).max() < 1e-9 and resid.max() < 1e-9
    dl = np.zeros(n)
    dl[n - 1] = 1e-4                                 # one cable 0.1 mm long: no point fits
    resid = forward_kinematics(L + dl, A)[1]
    d = p[:, None] - A[None]
    M = np.transpose(d / np.linalg.norm(d, axis=2, keepdims=True), (0, 2, 1))     # (K, 3, N)
    proj = np.eye(n) - np.transpose(M, (0, 2, 1)) @ np.linalg.solve(M @ np.transpose(M, (0, 2, 1)), M)
    want = np.abs(proj @ dl).max(axis=1)             # the part of dl no motion explains
    assert np.allclose(resid, want, rtol=1e-2, atol=5e-8)    # second order: dl^2 / |p - a|
    assert np.median(resid) > 1e-6


def test_fk_three_cables_follows_gravity():
    A = np.array([[1.0, 0.0, 0.0], [-0.5, 0.9, 0.0], [-0.5, -0.9, 0.0]])
    p = np.array([[0.1, 0.2, -1.0]])                 # below the anchors in a z-up frame
    L = np.linalg.norm(p[:, None] - A[None], axis=2)
    assert np.allclose(forward_kinematics(L, A, -1.0)[0], p, atol=1e-12)
    assert np.allclose(forward_kinematics(L, A, 1.0)[0], p * [1, 1, -1], atol=1e-12)


def lp_margins(M, w, lo, hi, batch: int = 500):
    """(K,) max t_k s.t. M_k tau_k = w_k, lo + t_k <= tau_k <= hi - t_k, by linprog (HiGHS), for
    M (K, 3, N) and w (K, 3): a batch of probes is one block-diagonal LP, whose sum of
    independent blocks is largest where each block is."""
    K, _, n = M.shape
    eye = np.eye(n)
    ub = sparse.csr_array(np.block([[-eye, np.ones((n, 1))], [eye, np.ones((n, 1))]]))
    eq = np.concatenate([M, np.zeros((K, 3, 1))], axis=2)
    out = []
    for i in range(0, K, batch):
        k = min(batch, K - i)
        r = linprog(np.tile(np.append(np.zeros(n), -1.0), k),
                    A_ub=sparse.block_diag([ub] * k, format="csr"),
                    b_ub=np.tile(np.concatenate([-lo, hi]), k),
                    A_eq=sparse.block_diag(list(eq[i:i + k]), format="csr"), b_eq=w[i:i + k].ravel(),
                    bounds=[(None, None)] * (k * (n + 1)), method="highs")
        assert r.status == 0, r.message
        out.append(r.x.reshape(k, n + 1)[:, n])
    return np.concatenate(out)


@pytest.mark.slow
@pytest.mark.parametrize("n, probes", [(4, 10000), (5, 4000), (6, 3000), (8, 3000)])
def test_margin_against_linprog(n, probes):
    rng = np.random.default_rng(100 + n)
    A = box_anchors(n, rng)
    P = rng.uniform(-0.6, 0.6, (3, probes)) + np.array([[0.0], [0.0], [1.0]])
    acc = rng.normal(0.0, 4.0, (3, probes))
    lo = rng.uniform(0.5, 3.0, n)
    hi = lo + rng.uniform(10.0, 60.0, n)
    t, per = tension_margins(P, acc, A, -9.81, lo, hi)
    d = P.T[:, None, :] - A[None]
    M = np.transpose(d / np.linalg.norm(d, axis=2, keepdims=True), (0, 2, 1))
    ref = lp_margins(M, np.array([0.0, 0.0, -9.81]) - acc.T, lo, hi)
    assert np.abs(t - ref).max() < 1e-7
    assert 0.05 < np.mean(ref > 0) < 0.95                  # feasible and infeasible probes
    if per is not None:
        assert np.allclose(per.min(axis=0), t)


def test_gravity_sign_of_the_frame():
    """The same geometry mirrored: z down with the mover under the anchors, z up with it
    over them, hold the same margins only with each frame's gravity."""
    rng = np.random.default_rng(7)
    A = box_anchors(4, rng)
    P = rng.uniform(-0.3, 0.3, (3, 200)) + np.array([[0.0], [0.0], [1.0]])
    acc = np.zeros_like(P)
    up, _ = tension_margins(P, acc, A, -9.81, 1.0, 50.0)
    flip = np.array([[1.0], [1.0], [-1.0]])
    down, _ = tension_margins(P * flip, acc, A * flip.T, 9.81, 1.0, 50.0)
    assert np.allclose(up, down)
    assert not np.allclose(up, tension_margins(P, acc, A, 9.81, 1.0, 50.0)[0])


# ---------------------------------------------------------------------------- planned

def helix(centre, radius=0.12, pitch=0.03, turns=1.5, ds=0.001):
    n = int(2 * np.pi * radius * turns / ds)
    t = np.linspace(0, 2 * np.pi * turns, n)
    c = np.asarray(centre, float)
    return c + np.column_stack([radius * np.cos(t) - radius, radius * np.sin(t),
                                pitch * t / (2 * np.pi)])


@pytest.fixture(scope="module")
def hang_plan():
    from cdpr_slice2traj import pipeline
    cfg = load_config(HANG)
    # rigid lines: with flex compensation a wrong tension also moves the geometry check
    # recovers (test_flex_compensation_is_undone covers that)
    cfg = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, line_stiffness_n=None))
    job = pipeline.plan_toolpaths(pipeline.toolpaths_from_points(helix((0.05, 0.0, 0.3))), cfg,
                                  rate_hz=cfg.output.rate_hz)
    blocks = list(pipeline.iter_samples(job))
    out = {k: np.concatenate([getattr(b, k) for b in blocks])
           for k in ("t_s", "length_m", "tension_n")}
    return cfg, np.round(out["t_s"], 9), np.round(out["length_m"], 9), np.round(out["tension_n"], 9)


@pytest.mark.slow
def test_hangprinter_plan_passes_and_its_corruptions_fail(hang_plan):
    cfg, t, L, tau = hang_plan
    r = check_arrays(t, L, cfg, tensions=tau)
    assert r.ok, format_report(r)
    assert r.quantity("tension_margin").worst >= -cfg.check.tension_tol_npkg
    bad = L.copy()
    bad[len(t) // 2, 1] += 1e-5                          # one length 10 um off
    r = check_arrays(t, bad, cfg, tensions=tau)
    assert "fk_residual" in {q.key for q in r.failures}
    assert r.quantity("fk_residual").sample == len(t) // 2
    fast = check_arrays(t / 1.01, L, cfg, tensions=tau)   # played 1 % faster
    assert not fast.ok
    wrong = tau.copy()
    wrong[len(t) // 3, 2] += 0.5                          # one tension 0.5 N off
    r = check_arrays(t, L, cfg, tensions=wrong)
    assert {q.key for q in r.failures} == {"written_tension_force"}
    assert r.quantity("written_tension_force").sample == len(t) // 3


@pytest.mark.slow
def test_flex_compensation_is_undone(hang_plan):
    cfg, t, L, tau = hang_plan
    text = HANG.read_text().replace("  mass_kg: 1.0\n", "  mass_kg: 1.0\n  line_stiffness_n: 20000.0\n")
    flex = load_config_text(text)
    U = np.asarray(cfg.robot.mechanical_advantage)
    free = np.round(L / (1.0 + tau / (U * 20000.0)), 9)      # what a compensating writer writes
    assert check_arrays(t, free, flex, tensions=tau).ok
    r = check_arrays(t, free, cfg, tensions=tau)            # read as rigid: lengths disagree
    assert "fk_residual" in {q.key for q in r.failures}
    with pytest.raises(ConfigError, match="robot.line_stiffness_n"):
        check_arrays(t, free, flex)
    assert dataclasses.replace(flex.robot).line_stiffness_n == 20000.0


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["csv", "mcap"])
def test_hangprinter_file_from_the_writers_passes(hang_plan, tmp_path, fmt):
    """The project's CSV (t1_n ..) and MCAP (cable_tension) writers: the tensions are
    read and checked, and one message with a tension missing is refused."""
    import importlib

    from cdpr_slice2traj.check.checker import check_trajectory
    from cdpr_slice2traj.errors import InputError
    from cdpr_slice2traj.types import SampleBlock

    cfg, t, L, tau = hang_plan
    A = cfg.anchors()
    k = len(t)
    p = forward_kinematics(L, A, -1.0)[0]
    blk = SampleBlock(index=np.arange(k), t_s=t, position_m=p, length_m=L, e_mm=np.zeros(k),
                      feature=np.ones(k, np.int8), gcode_line=np.zeros(k, np.int64),
                      speed_mps=np.zeros(k), tension_n=tau, motor_counts=None)
    path = tmp_path / f"h.{fmt}"
    with open(path, "wb") as fh:
        if fmt == "csv":
            importlib.import_module("cdpr_slice2traj.output.csvfile").write_csv(
                fh, iter([blk]), n_cables=4, columns=("tension",))
        else:
            importlib.import_module("cdpr_slice2traj.output.mcap").write_mcap(
                fh, iter([blk]), n_cables=4, anchors_m=A, rate_hz=1000.0,
                metadata={"rate_hz": "1000.0"})
    r = check_trajectory(path, cfg)
    assert r.ok, format_report(r)
    assert r.quantity("written_tension_margin").worst == pytest.approx(
        (tau - cfg.cable_tension_bounds_npkg()[0] * cfg.robot.mass_kg).min(), abs=1e-6)
    if fmt == "csv":
        text = path.read_text().splitlines()
        head = text[0].split(",")
        drop = head.index("t4_n")
        cut = [",".join(c for j, c in enumerate(line.split(",")) if j != drop) for line in text]
        part = tmp_path / "part.csv"
        part.write_text("\n".join(cut) + "\n")
        r = check_trajectory(part, cfg)                   # three of four: no tensions read
        assert "written_tension_margin" not in {q.key for q in r.quantities}
        flex = load_config_text(HANG.read_text().replace(
            "  mass_kg: 1.0\n", "  mass_kg: 1.0\n  line_stiffness_n: 20000.0\n"))
        with pytest.raises(ConfigError, match="line_stiffness_n"):
            check_trajectory(part, flex)
    else:
        from mcap.writer import CompressionType
        from mcap_protobuf.writer import Writer
        from test_check import sample_class

        cls = sample_class()
        odd = tmp_path / "odd.mcap"
        with open(odd, "wb") as fh:
            w = Writer(fh, chunk_size=1 << 14, compression=CompressionType.ZSTD)
            for j in range(200):
                m = cls(t=float(t[j]), cable_length=[float(x) for x in L[j]],
                        cable_tension=[float(x) for x in tau[j, :3 if j == 150 else 4]])
                ns = int(round(t[j] * 1e9))
                w.write_message("/cdpr/trajectory", m, log_time=ns, publish_time=ns)
            w.finish()
        with pytest.raises(InputError, match="message 150 .* 3 cable tensions"):
            check_trajectory(odd, cfg)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hangprinter-4", "suspended-4"])
def test_bundled_configs_sample_print_passes(name):
    from cdpr_slice2traj import pipeline
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    job = pipeline.plan_file(str(ROOT / "samples" / "cura_part.gcode"), cfg)
    blocks = list(pipeline.iter_samples(job))
    cat = lambda k: np.round(np.concatenate([getattr(b, k) for b in blocks]), 9)  # noqa: E731
    r = check_arrays(cat("t_s"), cat("length_m"), cfg, tensions=cat("tension_n"))
    assert r.ok, format_report(r)


def test_cli_flex_without_tensions_is_exit_2(tmp_path):
    from click.testing import CliRunner

    from cdpr_slice2traj.cli import main

    cfg_path = tmp_path / "flex.yaml"
    cfg_path.write_text(HANG.read_text().replace(
        "  mass_kg: 1.0\n", "  mass_kg: 1.0\n  line_stiffness_n: [2.0e+4, 2.0e+4, 2.0e+4, 3.0e+4]\n"))
    cfg = load_config(cfg_path)
    A = cfg.anchors()
    p = np.array([0.0, 0.0, 0.3]) + np.zeros((50, 3))
    L = np.linalg.norm(p[:, None] - A[None], axis=2)
    traj = tmp_path / "rest.csv"
    np.savetxt(traj, np.column_stack([np.arange(50) / 1000.0, L]), fmt="%.9f", delimiter=",",
               header="t_s,l1_m,l2_m,l3_m,l4_m", comments="")
    res = CliRunner().invoke(main, ["check", str(traj), "-c", str(cfg_path)])
    assert res.exit_code == 2 and "robot.line_stiffness_n" in res.output, res.output
