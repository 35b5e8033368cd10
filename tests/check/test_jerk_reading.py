"""One reading of the tangential jerk on both sides of the planner/checker wall: the
planner's own reading of its written samples (``mtts.sampled_jerk.stride_reading(P, dt,
h)``, which its safety net holds at the limit through ``check_reading``) equals the
checker's (``check.readings.motion``) on random smooth trajectories, at every rate, and
both sides choose the same stride h = max(1, round(0.002 rate)).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cdpr_slice2traj.check.readings import SLOW_MPS, jerk_stride, motion
from cdpr_slice2traj.mtts.sampled_jerk import stride, stride_reading


def trajectory(seed: int, rate: float, duration_s: float = 0.8) -> np.ndarray:
    """(m, 3) positions: a few random sinusoids per axis around (0, 0, 5) m on a warped
    clock that stops at both ends and in the middle, with rests of 12 samples before and
    after (so the slow branch is read too)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s * rate)) + 1) / rate
    w = 2 * np.pi * 2 / duration_s                # two stops: tau' = 1 - cos(w t) >= 0
    tau = t - np.sin(w * t) / w
    P = np.tile([0.0, 0.0, 5.0], (len(t), 1))
    for c in range(3):
        for _ in range(3):
            amp, f, ph = rng.uniform(0.005, 0.08), rng.uniform(0.2, 2.5), rng.uniform(0, 2 * np.pi)
            P[:, c] += amp * np.sin(2 * np.pi * f * tau + ph)
    return np.concatenate([np.repeat(P[:1], 12, axis=0), P, np.repeat(P[-1:], 12, axis=0)])


def _compare(P: np.ndarray, rate: float, planner):
    dt = 1.0 / rate
    h = jerk_stride(rate)
    mo = motion(np.ascontiguousarray(P.T), dt, h)
    mine = np.abs(mo.jerk_t_mps3)
    theirs = np.asarray(planner(P, dt, h))[2 * h:len(P) - 2 * h]
    # where a stride-h speed at k-h, k or k+h sits on the 1 mm/s switch, rounding may pick
    # either branch
    v = np.linalg.norm(P[2 * h:] - P[:-2 * h], axis=1) / (2 * h * dt)
    near = np.abs(v - SLOW_MPS) <= 1e-9
    far = ~(near[:len(v) - 2 * h] | near[h:len(v) - h] | near[2 * h:])
    assert far.mean() > 0.99
    mid, lo = v[h:len(v) - h] < SLOW_MPS, v[:len(v) - 2 * h] < SLOW_MPS
    assert np.count_nonzero(mid) > 0                     # the slow branch is exercised
    assert np.count_nonzero(lo & ~mid) > 0               # and the one-sided one
    np.testing.assert_allclose(theirs[far], mine[far], rtol=1e-9, atol=1e-6)
    return mine


@settings(max_examples=25, derandomize=True, deadline=None)
@given(seed=st.integers(0, 2 ** 31), rate=st.sampled_from([250.0, 400.0, 500.0]))
def test_the_readings_agree_at_one_sample(seed, rate):
    assert jerk_stride(rate) == stride(1.0 / rate) == 1
    _compare(trajectory(seed, rate), rate, stride_reading)


@settings(max_examples=25, derandomize=True, deadline=None)
@given(seed=st.integers(0, 2 ** 31), rate=st.sampled_from([1000.0, 1500.0, 2000.0, 4000.0]))
def test_the_readings_agree_at_stride_h(seed, rate):
    assert jerk_stride(rate) == stride(1.0 / rate) >= 2
    _compare(trajectory(seed, rate), rate, stride_reading)


def test_the_checkers_reading_is_exact_on_a_cubic():
    """A straight line s(t) = j t^3 / 6 + ...: every third difference is exactly j."""
    rate, j = 1000.0, 37.0
    t = np.arange(600) / rate + 0.05
    s = j * t ** 3 / 6 + 0.4 * t ** 2 + 0.1 * t
    u = np.array([0.6, 0.0, 0.8])
    P = np.array([0.0, 0.1, 4.8]) + s[:, None] * u
    mo = motion(np.ascontiguousarray(P.T), 1 / rate, jerk_stride(rate))
    np.testing.assert_allclose(mo.jerk_t_mps3, j, rtol=1e-6)
    np.testing.assert_allclose(mo.jerk_mps3, j, rtol=1e-6)


def team_definition(P, dt, h):
    """docs/model.md's definition written out per sample, rows 2h .. m-2h-1 (0 elsewhere)."""
    H = h * dt
    m = len(P)
    out = np.zeros(m)

    def v(k):
        return (P[k + h] - P[k - h]) / (2 * H)

    def at(k):
        a = (P[k + h] - 2 * P[k] + P[k - h]) / H ** 2
        return float(v(k) @ a) / float(np.linalg.norm(v(k)))

    for k in range(2 * h, m - 2 * h):
        slow_before, slow, slow_after = (np.linalg.norm(v(i)) < SLOW_MPS for i in (k - h, k, k + h))
        if slow or (slow_before and slow_after):
            out[k] = np.linalg.norm(P[k + 2 * h] - 2 * P[k + h] + 2 * P[k - h] - P[k - 2 * h]) \
                / (2 * H ** 3)
        elif slow_before:
            out[k] = abs(at(k + h) - at(k)) / H
        elif slow_after:
            out[k] = abs(at(k) - at(k - h)) / H
        else:
            out[k] = abs(at(k + h) - at(k - h)) / (2 * H)
    return out


@pytest.mark.parametrize("rate", [250.0, 1000.0, 2000.0])
def test_the_checkers_reading_is_the_team_definition(rate):
    _compare(trajectory(11, rate, duration_s=0.5), rate, team_definition)


def _s_curve(t, j, T):
    """A rest-to-rest move of jerk +j, -j, -j, +j for T each: s(t) (exact piecewise cubic)."""
    t = np.clip(t, 0.0, 4 * T)
    phase = np.minimum((t // T).astype(int), 3)
    knots = [(0.0, 0.0, 0.0)]                     # s, v, a at the start of each phase
    for jj in (j, -j, -j):
        s0, v0, a0 = knots[-1]
        knots.append((s0 + v0 * T + a0 * T * T / 2 + jj * T ** 3 / 6,
                      v0 + a0 * T + jj * T * T / 2, a0 + jj * T))
    s0, v0, a0 = (np.array(c)[phase] for c in zip(*knots))
    jj = np.array([j, -j, -j, j])[phase]
    u = t - phase * T
    return s0 + v0 * u + a0 * u ** 2 / 2 + jj * u ** 3 / 6


def _turn_at_a_stop(rate, j, T, angle_deg):
    """(m, 3) exact samples of two rest-to-rest moves (jerk j) meeting at a stop on a sample,
    the second turned by angle_deg from the first (180: back along the same line)."""
    n_stop = int(round((0.15 + 4 * T) * rate))
    t = np.arange(n_stop + int(round((4 * T + 0.15) * rate))) / rate
    th = np.radians(angle_deg)
    d1 = np.array([0.6, 0.8, 0.0])
    d2 = np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0], [0, 0, 1]]) @ d1
    t_stop = n_stop / rate
    s1, s2 = _s_curve(t - (t_stop - 4 * T), j, T), _s_curve(t - t_stop, j, T)
    return np.array([0.03, -0.05, 5.0]) + s1[:, None] * d1 + s2[:, None] * d2


@pytest.mark.parametrize("rate", [100.0, 200.0, 500.0, 1000.0])
@pytest.mark.parametrize("j", [47.0, 300.0])
def test_a_turn_at_a_stop_reads_no_more_than_its_jerk(rate, j):
    """Where the path turns at a stop (as between two subpaths), the tangent at the stop's
    sample points nowhere; a central difference through it read 52 m/s^3 on a 47 m/s^3
    reversal at 100 Hz. Read with the samples of both sides, the reading stays within the
    true jerk, on both sides of the wall, and still sees it."""
    dt, h = 1.0 / rate, jerk_stride(rate)
    for angle in range(0, 181, 30):
        for T in (0.02, 0.1):
            P = _turn_at_a_stop(rate, j, T, angle)
            mine = np.abs(motion(np.ascontiguousarray(P.T), dt, h).jerk_t_mps3)
            theirs = np.asarray(stride_reading(P, dt, h))[2 * h:len(P) - 2 * h]
            assert mine.max() <= j * (1 + 1e-6), (angle, T, mine.max())
            assert theirs.max() <= j * (1 + 1e-6), (angle, T, theirs.max())
            assert mine.max() >= 0.9 * j
