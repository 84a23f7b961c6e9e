"""Reference trajectories: derivatives against finite differences of the position, continuity at
the boundaries of blends and segments, a move's displacement, limits.

Finite-difference tolerances. For a derivative f' checked against (f(t+h) - f(t-h)) / 2h, the
truncation error is at most h^2 / 6 max|f'''| (Taylor); rounding adds about eps max|f| / h
from the values and eps t_max max|f'| / h from the rounded times t +- h (a shift of the sample
point by eps t). All three are bounded from each reference's closed form (the ``bounds`` of each
case, M_k >= max |q^(k)|, derived by hand), and the check allows twice their sum.
"""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from notc_pin.errors import ConfigError
from notc_pin.models import Move, QuinticPointToPoint, RampDwellReference, SumOfSines

H = 1e-4  # [s] finite-difference step
EPS = np.finfo(float).eps

# max over [0, 1] of |d^k s / dx^k| for the quintic s = 10x^3 - 15x^4 + 6x^5 (k = 0..5):
# s' = 30 x^2 (1-x)^2 peaks at x = 1/2 (1.875); s'' = 60 x (1-x)(1-2x) peaks at
# x = (3 - sqrt 3)/6 (60 / (6 sqrt 3) = 5.7735); s''' = 60 (1 - 6x + 6x^2) is 60 at the ends;
# s'''' = 60 (12x - 6) reaches 360; s''''' = 720.
QUINTIC_MAX = (1.0, 1.875, 60 / (6 * np.sqrt(3)) + 1e-12, 60.0, 360.0, 720.0)


def _check_derivatives(ref, times, bounds):
    """q, qd, qdd, qddd at ``times`` against central differences of q, qd, qdd."""
    t_max = float(np.max(np.abs(times))) + H
    sig = ref.sample(np.asarray(times))
    plus = ref.sample(np.asarray(times) + H)
    minus = ref.sample(np.asarray(times) - H)
    for k in range(3):  # d/dt of derivative k is derivative k + 1
        fd = (plus[k] - minus[k]) / (2 * H)
        tol = 2 * (H**2 / 6 * bounds[k + 3] + EPS * (bounds[k] + t_max * bounds[k + 1]) / H)
        err = np.max(np.abs(fd - sig[k + 1]))
        assert err <= tol, (k, err, tol)


def _away_from(times, breaks, margin=2 * H):
    times = np.asarray(times)
    keep = np.all(np.abs(times[:, None] - np.asarray(breaks)[None, :]) > margin, axis=1)
    return times[keep]


def _check_continuity(ref, breaks, bounds, orders=(0, 1, 2)):
    """Derivatives of the listed orders agree on both sides of each break (within the slope
    bound times the 2 delta gap)."""
    delta = 1e-9
    for b in breaks:
        lo, hi = ref.sample(b - delta), ref.sample(b + delta)
        for k in orders:
            tol = 2 * delta * bounds[k + 1] + 4 * EPS * max(bounds[k], 1.0)
            assert np.max(np.abs(hi[k] - lo[k])) <= tol, (b, k)


# --------------------------------------------------------------------------------------------
# ramp and dwell
# --------------------------------------------------------------------------------------------
V = (0.4, -0.25)  # [rad/s]
MOVES = (Move(0.5, 1.2, V, 0.1), Move(2.5, 0.8, V, 0.2))


def _ramp_bounds(q0):
    """Velocity blend v(x) = V (3x^2 - 2x^3), x = tau / tb: q''' = V (6 - 12x) / tb^2, at most
    6 |V| / tb^2; q'''' = -12 V / tb^3; q^(5) = 0. Non-overlapping moves: the max over moves."""
    vmax = max(abs(v) for v in V)
    tb = min(m.blend for m in MOVES)
    disp = sum(vmax * (m.duration - m.blend) for m in MOVES)
    return (
        abs(max(q0, key=abs)) + disp,
        vmax,
        6 * vmax / tb,
        6 * vmax / tb**2,
        12 * vmax / tb**3,
        0,
    )


def test_ramp_dwell_derivatives_match_finite_differences():
    q0 = (0.1, -0.2)
    ref = RampDwellReference(q0, MOVES)
    breaks = [
        t
        for m in MOVES
        for t in (m.start, m.start + m.blend, m.start + m.duration - m.blend, m.start + m.duration)
    ]
    times = _away_from(np.linspace(0.0, 4.0, 801), breaks)
    _check_derivatives(ref, times, _ramp_bounds(q0))


def test_ramp_dwell_is_continuous_to_the_acceleration_at_every_blend_edge():
    q0 = (0.1, -0.2)
    ref = RampDwellReference(q0, MOVES)
    bounds = _ramp_bounds(q0)
    for m in MOVES:
        edges = (m.start, m.start + m.blend, m.start + m.duration - m.blend, m.start + m.duration)
        _check_continuity(ref, edges, bounds)
        # the jerk jumps from 0 to q''' = 6 V / tb^2 where the blend starts
        # (x = 1e-9 / tb past the edge; rounding tau = t - start moves x by ~eps start / 1e-9
        # relative, so the jerk 6 - 12 x by ~12 x of that: ~1e-14 relative)
        jerk = ref.sample(m.start + 1e-9)[3]
        expect = 6 * np.array(V) / m.blend**2 * (1 - 2e-9 / m.blend)
        np.testing.assert_allclose(jerk, expect, rtol=1e-12)
        assert np.all(ref.sample(m.start - 1e-9)[3] == 0)


def test_move_displaces_by_velocity_times_duration_minus_blend():
    q0 = np.array([0.1, -0.2])
    ref = RampDwellReference(q0, MOVES)
    after_first = ref.sample(MOVES[0].start + MOVES[0].duration + 0.3)
    d1 = np.array(V) * (MOVES[0].duration - MOVES[0].blend)  # 1.1 s of cruise-equivalent
    np.testing.assert_allclose(after_first[0], q0 + d1, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(after_first[1], 0.0)  # at rest in the dwell
    end = ref.sample(10.0)[0]
    d2 = np.array(V) * (MOVES[1].duration - MOVES[1].blend)
    np.testing.assert_allclose(end, q0 + d1 + d2, rtol=0, atol=1e-14)
    # cruise velocity in the middle of a move
    np.testing.assert_allclose(ref.sample(1.1)[1], V, rtol=0, atol=1e-15)


def test_move_refuses_bad_timing():
    with pytest.raises(ConfigError, match="Move.blend=0.6 s must be at most half"):
        Move(0.0, 1.0, (1.0,), 0.6)
    with pytest.raises(ConfigError, match="move 0 has 1 velocities; the reference has 2 joints"):
        RampDwellReference((0.0, 0.0), [Move(0.0, 1.0, (1.0,))])


# --------------------------------------------------------------------------------------------
# quintic point to point
# --------------------------------------------------------------------------------------------
WAYPOINTS = [(0.0, 0.5), (0.8, -0.4), (0.3, 0.2)]
MOVE_TIME, DWELL = (1.0, 0.6), 0.5


def _quintic_bounds():
    """q^(k) = delta s^(k)(x) / T^k on each move: bound |delta|max * max|s^(k)| / T_min^k."""
    d = np.max(np.abs(np.diff(np.array(WAYPOINTS), axis=0)))
    T = min(MOVE_TIME)
    qmax = np.max(np.abs(WAYPOINTS))
    return (qmax, *(d * QUINTIC_MAX[k] / T**k for k in range(1, 6)))


def test_quintic_derivatives_match_finite_differences():
    ref = QuinticPointToPoint(WAYPOINTS, MOVE_TIME, DWELL)
    breaks = [t for kind, t0, t1 in ref.segments() for t in (t0, t1)]
    times = _away_from(np.linspace(0.0, ref.end_time + 1.0, 701), breaks)
    _check_derivatives(ref, times, _quintic_bounds())


def test_quintic_segments_join_at_rest_and_hit_the_waypoints():
    ref = QuinticPointToPoint(WAYPOINTS, MOVE_TIME, DWELL)
    # move k starts at dwell (k + 1) + sum of the earlier move times
    assert [s for kind, s, _ in ref.segments() if kind == "move"] == [0.5, 2.0]
    assert ref.end_time == pytest.approx(2.6, abs=1e-15)
    _check_continuity(ref, [t for _, t0, t1 in ref.segments() for t in (t0, t1)], _quintic_bounds())
    for k, (_, _, t1) in enumerate(s for s in ref.segments() if s[0] == "move"):
        q, qd, qdd, _ = ref.sample(t1)
        np.testing.assert_allclose(q, WAYPOINTS[k + 1], rtol=0, atol=1e-15)
        assert np.all(qd == 0) and np.all(qdd == 0)
    # half way through a move: s(1/2) = 1/2 and s'(1/2) = 1.875 (closed form of the quintic)
    q, qd, _, _ = ref.sample(0.5 + 0.5)
    delta = np.subtract(WAYPOINTS[1], WAYPOINTS[0])
    np.testing.assert_allclose(q, np.add(WAYPOINTS[0], 0.5 * delta), rtol=0, atol=1e-15)
    np.testing.assert_allclose(qd, 1.875 * delta / MOVE_TIME[0], rtol=1e-14)


def test_quintic_refuses_a_waypoint_outside_the_limits_naming_the_joint():
    with pytest.raises(ConfigError, match="joint 2 leaves its limits \\[-0.3, 1\\] rad"):
        QuinticPointToPoint(WAYPOINTS, MOVE_TIME, DWELL, lower=(-1.0, -0.3), upper=(1.0, 1.0))
    with pytest.raises(ConfigError, match="move_time has 3 entries for 2 moves"):
        QuinticPointToPoint(WAYPOINTS, (1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match="dwell must be >= 0 s"):
        QuinticPointToPoint(WAYPOINTS, 1.0, -1.0)


# --------------------------------------------------------------------------------------------
# sum of sines
# --------------------------------------------------------------------------------------------
CENTER = (0.2, -0.1)
AMPS = ((0.3, 0.1), (0.05, 0.2))
FREQS = (0.5, 1.3)
PHASES = ((0.0, 1.0), (0.4, -0.7))
RAMP = 0.8


def _sines_bounds():
    """q - c = s(t / r) y(t), y^(j) bounded by Y_j = sum |a| w^j; by Leibniz
    |q^(k)| <= sum_j C(k, j) (max|s^(j)| / r^j) Y_(k-j)."""
    a = np.abs(np.array(AMPS))
    w = 2 * np.pi * np.array(FREQS)
    Y = [float(np.max((a * w**j).sum(axis=1))) for j in range(6)]
    out = [max(abs(c) for c in CENTER) + Y[0]]
    for k in range(1, 6):
        out.append(sum(comb(k, j) * QUINTIC_MAX[j] / RAMP**j * Y[k - j] for j in range(k + 1)))
    return tuple(out)


def test_sines_derivatives_match_finite_differences_in_and_after_the_fade():
    ref = SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP)
    times = _away_from(np.linspace(0.0, 4.0, 801), [0.0, RAMP])
    _check_derivatives(ref, times, _sines_bounds())


def test_sines_start_at_rest_and_join_the_pure_sines_smoothly():
    ref = SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP)
    q, qd, qdd, _ = ref.sample(0.0)
    np.testing.assert_array_equal(q, CENTER)
    assert np.all(qd == 0) and np.all(qdd == 0)
    _check_continuity(ref, [0.0, RAMP], _sines_bounds())
    # after the fade: the closed form c + sum a sin(2 pi f t + phi)
    t = 2.345
    expect = np.array(CENTER) + (
        np.array(AMPS) * np.sin(2 * np.pi * np.array(FREQS) * t + np.array(PHASES))
    ).sum(axis=1)
    np.testing.assert_allclose(ref.sample(t)[0], expect, rtol=0, atol=1e-15)


def test_sines_refuse_a_reach_outside_the_limits_naming_the_joint():
    # joint 1 reaches 0.2 + 0.4 = 0.6 rad > 0.5
    with pytest.raises(ConfigError, match="joint 1 leaves its limits"):
        SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP, lower=(-1.0, -1.0), upper=(0.5, 1.0))
    SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP, lower=(-1.0, -1.0), upper=(0.61, 1.0))
    with pytest.raises(ConfigError, match="frequencies > 0 Hz"):
        SumOfSines(CENTER, AMPS, (0.5, 0.0))
