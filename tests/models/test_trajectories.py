"""Reference trajectories: derivatives against finite differences of the position, continuity at
the boundaries of blends and segments, a move's displacement, limits.

Finite-difference tolerances. For a derivative f' checked against (f(t+h) - f(t-h)) / 2h, the
truncation error is at most h^2 / 6 max|f'''| (Taylor); rounding adds about eps max|f| / h
from the values and eps t_max max|f'| / h from the rounded times t +- h (a shift of the sample
point by eps t). All three are bounded from each reference's closed form (the ``bounds`` of each
case, M_k >= max |q^(k)|, derived by hand), and the check allows twice their sum.
"""

from __future__ import annotations

import dataclasses
import json
from math import comb

import numpy as np
import pytest

from notc_pin.errors import ConfigError
from notc_pin.models import (
    REFERENCE_KINDS,
    ConfigurationReference,
    Move,
    QuinticPointToPoint,
    RampDwellReference,
    Reference,
    ReferenceSpec,
    SumOfSines,
    paper_reference,
    reference_from_dict,
    tangent_limits,
)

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


# --------------------------------------------------------------------------------------------
# moves and the ramp-dwell reference: validation, closed-form values, tables
# --------------------------------------------------------------------------------------------
def test_move_defaults_and_conversions():
    m = Move(1, 2, [0.5])
    assert m.blend == 0.05  # the paper's blend [s]
    assert (type(m.start), type(m.duration), m.velocity) == (float, float, (0.5,))
    Move(0.0, 1.0, (1.0,), 0.5)  # a blend of exactly half the duration: no cruise, allowed


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"start": float("nan")}, "Move.start"),
        ({"duration": 0.0}, "Move.duration"),
        ({"blend": 0.0}, "Move.blend"),
        ({"velocity": ("fast",)}, "Move.velocity"),
    ],
)
def test_move_errors_start_with_the_field(kwargs, field):
    args = {"start": 0.0, "duration": 1.0, "velocity": (1.0,), "blend": 0.1} | kwargs
    with pytest.raises(ConfigError, match=f"^{field} "):
        Move(**args)


def test_ramp_values_inside_the_blends_by_hand():
    # one joint, V = 2 rad/s, start 1 s, duration 1 s, blend tb = 0.2 s, q0 = 0.5 rad
    V, tb, q0 = 2.0, 0.2, 0.5
    ref = RampDwellReference((q0,), [Move(1.0, 1.0, (V,), tb)])
    # a quarter into the blend in, x = 1/4: v = V (3x^2 - 2x^3) = V 5/32; the position is
    # V tb (x^3 - x^4 / 2) = V tb 7/512; a = V / tb (6x - 6x^2) = V / tb 9/8; j = V/tb^2 (6 - 12x)
    q, qd, qdd, qddd = (float(a[0]) for a in ref.sample(1.05))
    assert q == pytest.approx(q0 + V * tb * 7 / 512, rel=1e-14)
    assert qd == pytest.approx(V * 5 / 32, rel=1e-14)
    assert qdd == pytest.approx(V / tb * 9 / 8, rel=1e-14)
    assert qddd == pytest.approx(V / tb**2 * 3, rel=1e-12)
    # cruise at tau = 0.5 s: q0 + V (tb / 2 + (tau - tb)), the blend in giving V tb / 2
    q, qd, qdd, qddd = (float(a[0]) for a in ref.sample(1.5))
    assert (q, qd, qdd, qddd) == pytest.approx((q0 + V * (0.1 + 0.3), V, 0.0, 0.0), rel=1e-14)
    # a quarter before the end, w = (D - tau) / tb = 1/4: v = V 5/32, decelerating with
    # a = -V / tb 9/8, j = V / tb^2 (6 - 12 w) = 3 V / tb^2; the position misses V tb 7/512
    # of the full displacement V (D - tb)
    q, qd, qdd, qddd = (float(a[0]) for a in ref.sample(1.95))
    assert q == pytest.approx(q0 + V * 0.8 - V * tb * 7 / 512, rel=1e-14)
    assert qd == pytest.approx(V * 5 / 32, rel=1e-13)
    assert qdd == pytest.approx(-V / tb * 9 / 8, rel=1e-13)
    assert qddd == pytest.approx(V / tb**2 * 3, rel=1e-12)


def test_reference_shapes_for_scalar_and_grid_times():
    ref = RampDwellReference((0.1, -0.2), MOVES)
    assert ref.nq == 2
    assert all(a.shape == (2,) for a in ref.sample(1.0))
    assert all(a.shape == (3, 2) for a in ref.sample(np.array([0.0, 1.0, 2.0])))
    grid = ref.sample_grid([[0.0, 1.0], [2.0, 3.0]])  # any shape of times: flattened
    assert all(a.shape == (4, 2) for a in grid)
    np.testing.assert_array_equal(grid[0][1], ref.sample(1.0)[0])


def test_paper_reference_is_the_published_one():
    ref = paper_reference()
    assert ref.q0.tolist() == [0.0, 0.0]
    assert [(m.start, m.duration, m.velocity, m.blend) for m in ref.moves] == [
        (1.5, 1.5, (-0.048, -0.048), 0.05),
        (6.5, 1.5, (-0.048, -0.048), 0.05),
    ]
    # each move displaces by -0.048 x (1.5 - 0.05) = -0.0696 rad
    np.testing.assert_allclose(ref.sample(5.0)[0], [-0.0696] * 2, rtol=1e-13)
    np.testing.assert_allclose(ref.sample(9.0)[0], [-0.1392] * 2, rtol=1e-13)


def test_ramp_dwell_table_round_trip():
    ref = RampDwellReference((0.1, -0.2), MOVES)
    d = ref.to_dict()
    assert d == {
        "type": "ramp_dwell",
        "q0": [0.1, -0.2],
        "moves": [
            {"start": 0.5, "duration": 1.2, "velocity": [0.4, -0.25], "blend": 0.1},
            {"start": 2.5, "duration": 0.8, "velocity": [0.4, -0.25], "blend": 0.2},
        ],
    }
    again = reference_from_dict(d)
    assert isinstance(again, RampDwellReference)
    times = np.linspace(0, 4, 81)
    for a, b in zip(again.sample(times), ref.sample(times), strict=True):
        np.testing.assert_array_equal(a, b)
    # blend defaults to 0.05 s, moves to none
    (mv,) = RampDwellReference.from_dict(
        {"q0": [0.0], "moves": [{"start": 0.0, "duration": 1.0, "velocity": [1.0]}]}
    ).moves
    assert mv.blend == 0.05
    still = RampDwellReference.from_dict({"q0": [0.3]})
    assert still.moves == () and still.sample(5.0)[0].tolist() == [0.3]


def test_ramp_dwell_refuses_a_bad_start():
    with pytest.raises(ConfigError, match="^RampDwellReference.q0 "):
        RampDwellReference((0.0, float("inf")), [])


def test_base_reference_has_no_table():
    class Still(Reference):
        nq = 1

        def sample(self, t):
            return (np.zeros(1),) * 4

    with pytest.raises(ConfigError, match="Still cannot be described as a table"):
        Still().to_dict()


# --------------------------------------------------------------------------------------------
# quintic: validation, one waypoint, tables, limits
# --------------------------------------------------------------------------------------------
def test_quintic_with_one_waypoint_holds_it():
    ref = QuinticPointToPoint([(0.3, -0.1)], dwell=0.7)
    assert ref.nq == 2 and ref.end_time == 0.0
    assert ref.segments() == [("dwell", 0.0, 0.7)]
    q, qd, qdd, qddd = ref.sample(np.array([0.0, 5.0]))
    np.testing.assert_array_equal(q, [[0.3, -0.1]] * 2)
    assert not np.any(qd) and not np.any(qdd) and not np.any(qddd)
    assert ref.to_dict()["move_time"] == [1.0]


def test_quintic_jerk_and_acceleration_by_hand():
    # s''' = 60 (1 - 6x + 6x^2): 60 at the ends, -30 in the middle; s''(1/4) = 60 (3/16)(1/2)
    ref = QuinticPointToPoint([(0.0,), (2.0,)], move_time=0.5, dwell=1.0)
    T, d = 0.5, 2.0
    _, _, qdd, qddd = ref.sample(1.0 + T / 2)
    assert float(qddd[0]) == pytest.approx(-30 * d / T**3, rel=1e-13)
    _, _, qdd, _ = ref.sample(1.0 + T / 4)
    assert float(qdd[0]) == pytest.approx(60 * 3 / 16 * 0.5 * d / T**2, rel=1e-13)
    # scalar move_time applies to every move, per-move ones each to theirs
    ref = QuinticPointToPoint(WAYPOINTS, 0.4, 0.1)
    assert ref.move_time.tolist() == [0.4, 0.4]
    assert ref.starts.tolist() == pytest.approx([0.1, 0.6], abs=1e-15)


def test_quintic_table_round_trip_and_defaults():
    ref = QuinticPointToPoint(WAYPOINTS, MOVE_TIME, DWELL)
    d = ref.to_dict()
    assert d == {
        "type": "quintic",
        "waypoints": [list(w) for w in WAYPOINTS],
        "move_time": list(MOVE_TIME),
        "dwell": DWELL,
    }
    again = reference_from_dict(d)
    times = np.linspace(0, 4, 81)
    for a, b in zip(again.sample(times), ref.sample(times), strict=True):
        np.testing.assert_array_equal(a, b)
    default = QuinticPointToPoint.from_dict({"waypoints": WAYPOINTS})
    assert default.move_time.tolist() == [1.0, 1.0] and default.dwell == 1.0


@pytest.mark.parametrize(
    "waypoints, match",
    [
        ([("a", 1.0)], "must be a \\(k, nq\\) table of numbers"),
        ([[0.0, 1.0], [1.0]], "must be a \\(k, nq\\) table of numbers"),
        ([0.0, 1.0], "non-empty \\(k, nq\\) table of finite numbers \\[rad\\], got shape \\(2,\\)"),
        (np.zeros((0, 2)), "non-empty"),
        ([(0.0, float("nan"))], "non-empty"),
    ],
)
def test_quintic_refuses_bad_waypoints(waypoints, match):
    with pytest.raises(ConfigError, match="^QuinticPointToPoint.waypoints .*" + match):
        QuinticPointToPoint(waypoints)


def test_quintic_refuses_bad_timing_naming_the_field():
    with pytest.raises(ConfigError, match="^QuinticPointToPoint.move_time\\[1\\] \\[s\\] "):
        QuinticPointToPoint(WAYPOINTS, (1.0, 0.0))
    with pytest.raises(ConfigError, match="^QuinticPointToPoint.dwell \\[s\\] "):
        QuinticPointToPoint(WAYPOINTS, 1.0, float("nan"))
    with pytest.raises(ConfigError, match="^QuinticPointToPoint.dwell must be >= 0 s, got -1"):
        QuinticPointToPoint(WAYPOINTS, 1.0, -1.0)
    QuinticPointToPoint(WAYPOINTS, 1.0, 0.0)  # no dwell at all is allowed


def test_limits_one_sided_exact_and_sized():
    # waypoints reach 0.8 and -0.4 on joint 1, 0.5 and -0.4 on joint 2
    QuinticPointToPoint(WAYPOINTS, lower=(-0.4, -0.4))  # exactly on the limit: inside
    QuinticPointToPoint(WAYPOINTS, upper=(0.8, 0.5))
    with pytest.raises(ConfigError, match="joint 1 leaves its limits \\[-inf, 0.7\\] rad "):
        QuinticPointToPoint(WAYPOINTS, upper=(0.7, 1.0))
    with pytest.raises(ConfigError, match="joint 2 leaves its limits \\[-0.3, inf\\] rad "):
        QuinticPointToPoint(WAYPOINTS, lower=(-1.0, -0.3))
    # the message gives the range the joint reaches
    with pytest.raises(ConfigError, match="\\(reaches 0 .. 0.8 rad\\)$"):
        QuinticPointToPoint(WAYPOINTS, upper=(0.7, 1.0))
    # 1e-12 rad of rounding is tolerated, 1e-9 is not
    QuinticPointToPoint(WAYPOINTS, upper=(0.8 - 1e-13, 0.5))
    with pytest.raises(ConfigError, match="joint 1 leaves"):
        QuinticPointToPoint(WAYPOINTS, upper=(0.8 - 1e-9, 0.5))
    with pytest.raises(ConfigError, match="joint 1 leaves"):
        QuinticPointToPoint(WAYPOINTS, lower=(0.0 + 1e-9, -1.0))
    for lower, upper, sizes in (((-1.0,), None, "1/2"), (None, (1.0, 1.0, 1.0), "2/3")):
        with pytest.raises(
            ConfigError,
            match=f"^QuinticPointToPoint.waypoints: joint limits have {sizes} entries, "
            "the reference has 2 joints",
        ):
            QuinticPointToPoint(WAYPOINTS, lower=lower, upper=upper)


# --------------------------------------------------------------------------------------------
# sum of sines: validation, per-joint frequencies, default phases, tables
# --------------------------------------------------------------------------------------------
def test_sines_closed_form_derivatives_after_the_fade():
    ref = SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP)
    t = 2.345
    a, w, p = np.array(AMPS), 2 * np.pi * np.array(FREQS), np.array(PHASES)
    arg = w * t + p
    q, qd, qdd, qddd = ref.sample(t)
    # q = c + sum a sin(arg): derivatives a w cos, -a w^2 sin, -a w^3 cos (a few ulps each)
    np.testing.assert_allclose(qd, (a * w * np.cos(arg)).sum(1), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(qdd, (-a * w**2 * np.sin(arg)).sum(1), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(qddd, (-a * w**3 * np.cos(arg)).sum(1), rtol=1e-13, atol=1e-13)


def test_sines_fade_in_by_hand():
    # one joint, one sine a sin(2 pi f t), f = 0.25 Hz, ramp r = 1 s; at t = r / 2:
    # w(1/2) = 1/2, w' = 1.875 / r, w'' = 0, w''' = -30 / r^3 (quintic), y = a sin(pi / 4)
    a, f, r = 0.2, 0.25, 1.0
    ref = SumOfSines((0.1,), ((a,),), (f,), ramp=r)
    om = 2 * np.pi * f
    y = (a * np.sin(om * 0.5), a * om * np.cos(om * 0.5), -a * om**2 * np.sin(om * 0.5))
    y3 = -a * om**3 * np.cos(om * 0.5)
    s = (0.5, 1.875 / r, 0.0, -30 / r**3)
    q, qd, qdd, qddd = (float(v[0]) for v in ref.sample(0.5))
    assert q == pytest.approx(0.1 + s[0] * y[0], rel=1e-14)
    assert qd == pytest.approx(s[1] * y[0] + s[0] * y[1], rel=1e-13)
    assert qdd == pytest.approx(s[2] * y[0] + 2 * s[1] * y[1] + s[0] * y[2], rel=1e-13)
    expect = s[3] * y[0] + 3 * s[2] * y[1] + 3 * s[1] * y[2] + s[0] * y3
    assert qddd == pytest.approx(expect, rel=1e-13)


def test_sines_per_joint_frequencies_and_zero_phases():
    freqs = ((0.5, 1.0), (0.25, 2.0))
    ref = SumOfSines(CENTER, AMPS, freqs, ramp=0.5)
    assert ref.phases.tolist() == [[0.0, 0.0], [0.0, 0.0]]
    t = 1.7
    expect = np.array(CENTER) + (np.array(AMPS) * np.sin(2 * np.pi * np.array(freqs) * t)).sum(1)
    np.testing.assert_allclose(ref.sample(t)[0], expect, rtol=0, atol=1e-15)
    assert ref.nq == 2 and all(v.shape == (5, 2) for v in ref.sample(np.arange(5.0)))


def test_sines_table_round_trip_and_defaults():
    ref = SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP)
    d = ref.to_dict()
    assert d == {
        "type": "sum_of_sines",
        "center": list(CENTER),
        "amplitudes": [list(a) for a in AMPS],
        "frequencies": [list(FREQS)] * 2,
        "phases": [list(p) for p in PHASES],
        "ramp": RAMP,
    }
    again = reference_from_dict(d)
    times = np.linspace(0, 4, 81)
    for a, b in zip(again.sample(times), ref.sample(times), strict=True):
        np.testing.assert_array_equal(a, b)
    default = SumOfSines.from_dict({"center": CENTER, "amplitudes": AMPS, "frequencies": FREQS})
    assert default.ramp == 1.0 and not np.any(default.phases)


def test_sines_refuse_bad_tables_naming_the_field():
    with pytest.raises(ConfigError, match="^SumOfSines.center \\[rad\\] "):
        SumOfSines((0.0, "x"), AMPS, FREQS)
    with pytest.raises(ConfigError, match="^SumOfSines.amplitudes must be a \\(2, K\\) table"):
        SumOfSines(CENTER, ((0.1, 0.2), (0.3,)), FREQS)
    with pytest.raises(ConfigError, match="^SumOfSines.amplitudes must be a \\(2, K\\) table"):
        SumOfSines(CENTER, (0.1, 0.2, 0.3), FREQS)  # 3 amplitudes do not split over 2 joints
    for amps, freqs in (((0.1, float("nan")), (1.0,)), ((0.1, 0.2), (float("inf"),))):
        with pytest.raises(ConfigError, match="frequencies > 0 Hz"):
            SumOfSines(CENTER, amps, freqs)
    with pytest.raises(ConfigError, match="frequencies > 0 Hz"):
        SumOfSines(CENTER, AMPS, (0.5, -1.0))
    with pytest.raises(ConfigError, match="^SumOfSines.ramp \\[s\\] "):
        SumOfSines(CENTER, AMPS, FREQS, ramp=0.0)
    # the reach check uses |a|: negative amplitudes reach as far
    with pytest.raises(ConfigError, match="joint 1 leaves"):
        SumOfSines(CENTER, ((-0.3, -0.1), (0.05, 0.2)), FREQS, lower=(-0.15, -1.0))
    # joint 2 reaches -0.1 - 0.25 = -0.35 exactly on its lower limit: inside
    SumOfSines(CENTER, AMPS, FREQS, lower=(-1.0, -0.35), upper=(0.6, 0.15))


# --------------------------------------------------------------------------------------------
# configuration space, joint limits of a model, the configurable spec, tables
# --------------------------------------------------------------------------------------------
def _model(limits, continuous=()):
    """A serial chain of revolute joints about y with position limits (lo, hi) [rad]; the indices
    in ``continuous`` are continuous (unbounded, stored as cos, sin)."""
    import pinocchio as pin

    model = pin.Model()
    parent = 0
    for k in range(len(limits)):
        joint = pin.JointModelRUBY() if k in continuous else pin.JointModelRY()
        parent = model.addJoint(parent, joint, pin.SE3.Identity(), f"j{k}")
    lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for k, lim in enumerate(limits):
        if k not in continuous:
            iq = model.joints[k + 1].idx_q
            lo[iq], hi[iq] = lim
    model.lowerPositionLimit, model.upperPositionLimit = lo, hi
    return model


def test_configuration_reference_maps_continuous_joints_to_cos_sin():
    model = _model([(-1, 1), None, (-1, 1)], continuous=(1,))
    angles = QuinticPointToPoint([(0.0, 0.0, 0.0), (0.4, 2.5, -0.3)], 1.0, 0.5)
    ref = ConfigurationReference(model, angles)
    assert ref.nq == 4  # 1 + 2 + 1
    for t in (0.25, 1.0, 3.0):
        a, da, dda, ddda = angles.sample(t)
        q, qd, qdd, qddd = ref.sample(t)
        np.testing.assert_allclose(q, [a[0], np.cos(a[1]), np.sin(a[1]), a[2]], atol=1e-15)
        for x, y in ((qd, da), (qdd, dda), (qddd, ddda)):  # tangent space: unchanged
            np.testing.assert_array_equal(x, y)
    times = np.array([0.25, 1.0, 3.0])
    q = ref.sample(times)[0]
    a = angles.sample(times)[0]
    assert q.shape == (3, 4)
    np.testing.assert_allclose(q[:, 1:3], np.stack([np.cos(a[:, 1]), np.sin(a[:, 1])], 1))
    with pytest.raises(
        ConfigError, match="reference has 2 joint coordinates, the model has nv = 3"
    ):
        ConfigurationReference(model, QuinticPointToPoint([(0.0, 0.0)]))


def test_tangent_limits_per_velocity_dimension():
    model = _model([(-1.0, 2.0), None, (0.0, 0.0), (-1e11, 1e11), (-0.5, 0.25)], continuous=(1,))
    lo, hi = tangent_limits(model)
    # continuous joint, lower = upper = 0 (no limits given), +-1e11: all unbounded
    assert lo.tolist() == [-1.0, -np.inf, -np.inf, -np.inf, -0.5]
    assert hi.tolist() == [2.0, np.inf, np.inf, np.inf, 0.25]
    lo, hi = tangent_limits(_model([(-1e10, 1e10)]))  # 1e10 itself is still a limit
    assert (lo.tolist(), hi.tolist()) == ([-1e10], [1e10])


def test_spec_defaults_and_validation():
    s = ReferenceSpec()
    assert (s.kind, s.home, s.waypoints, s.amplitude, s.moves) == ("quintic", (), (), (0.3,), 4)
    assert (s.move_time, s.dwell, s.frequencies, s.ramp, s.margin) == (
        1.0,
        1.0,
        (0.2, 0.5),
        1.0,
        0.05,
    )
    ReferenceSpec(dwell=0.0, margin=0.0, moves=1)  # zero dwell and margin, one move: allowed
    bad = [
        ({"kind": "spline"}, "^ReferenceSpec.kind must be 'quintic' or 'sines'"),
        ({"home": ("x",)}, "^ReferenceSpec.home \\[rad\\] "),
        ({"amplitude": (float("nan"),)}, "^ReferenceSpec.amplitude \\[rad\\] "),
        ({"waypoints": (("x",),)}, "^waypoint "),
        ({"frequencies": ("x",)}, "^ReferenceSpec.frequencies \\[Hz\\] "),
        ({"moves": 0}, "^ReferenceSpec.moves must be an integer >= 1"),
        ({"moves": 2.0}, "^ReferenceSpec.moves must be an integer >= 1"),
        ({"moves": True}, "^ReferenceSpec.moves must be an integer >= 1"),
        ({"move_time": 0.0}, "^ReferenceSpec.move_time \\[s\\] "),
        ({"ramp": 0.0}, "^ReferenceSpec.ramp \\[s\\] "),
        ({"dwell": -1.0}, "^ReferenceSpec.dwell \\[s\\] "),
        ({"margin": -1.0}, "^ReferenceSpec.margin \\[rad\\] "),
    ]
    for kwargs, match in bad:
        with pytest.raises(ConfigError, match=match):
            ReferenceSpec(**kwargs)
    s = ReferenceSpec(home=[0, 1], amplitude=[1], waypoints=[[1, 2]], move_time=2, ramp=3)
    assert (s.home, s.amplitude, s.waypoints) == ((0.0, 1.0), (1.0,), ((1.0, 2.0),))
    assert (type(s.move_time), type(s.ramp), type(s.dwell), type(s.margin)) == (float,) * 4


# three revolute joints: wide, offset, narrow (0.1 rad wide after the margin)
LIMITS = [(-1.0, 1.0), (0.2, 2.0), (0.1, 0.3)]


def test_spec_home_is_zero_moved_inside_the_limits_or_their_midpoint():
    # margin 0.05: [-0.95, 0.95], [0.25, 1.95], [0.15, 0.25]; amplitude 0.3 needs
    # home in [-0.65, 0.65], [0.55, 1.65], and no room on the third: its midpoint 0.2
    ref = ReferenceSpec(amplitude=(0.3,), moves=2, move_time=0.5, dwell=0.25).build(_model(LIMITS))
    assert isinstance(ref, QuinticPointToPoint)
    np.testing.assert_allclose(ref.waypoints[0], [0.0, 0.55, 0.2], atol=1e-15)
    # automatic waypoints: home + amplitude (+1, -1, +1), then (-1, +1, -1), clipped to the limits
    np.testing.assert_allclose(ref.waypoints[1], [0.3, 0.25, 0.25], atol=1e-15)
    np.testing.assert_allclose(ref.waypoints[2], [-0.3, 0.85, 0.15], atol=1e-15)
    assert ref.waypoints.shape == (3, 3)
    assert ref.move_time.tolist() == [0.5, 0.5] and ref.dwell == 0.25
    # the limits passed on are the model's minus the margin: a waypoint outside is refused
    with pytest.raises(ConfigError, match="joint 2 leaves its limits \\[0.25, 1.95\\] rad"):
        ReferenceSpec(waypoints=((0.0, 0.22, 0.2),), margin=0.05).build(_model(LIMITS))


def test_spec_given_home_per_joint_amplitude_and_explicit_waypoints():
    spec = ReferenceSpec(home=(0.1, 1.0, 0.2), amplitude=(0.2, 0.4, 0.01), moves=1, margin=0.0)
    ref = spec.build(_model(LIMITS))
    np.testing.assert_allclose(ref.waypoints, [[0.1, 1.0, 0.2], [0.3, 0.6, 0.21]], atol=1e-15)
    wide = _model([(-1.0, 1.0)] * 3)
    wp = ReferenceSpec(home=(0.0,), waypoints=((0.5, 0.5, 0.2), (0.0,))).build(wide)
    np.testing.assert_allclose(wp.waypoints, [[0, 0, 0], [0.5, 0.5, 0.2], [0, 0, 0]], atol=0)
    with pytest.raises(
        ConfigError, match="^ReferenceSpec.amplitude has 2 entries, the robot has 3"
    ):
        ReferenceSpec(amplitude=(0.1, 0.2)).build(_model(LIMITS))


def test_spec_sines_split_the_amplitude_and_stagger_the_phases():
    spec = ReferenceSpec(kind="sines", amplitude=(0.3,), frequencies=(0.2, 0.5, 1.0), ramp=0.5)
    ref = spec.build(_model([(-1.0, 1.0), (-2.0, 2.0)]))
    assert isinstance(ref, SumOfSines)
    np.testing.assert_allclose(ref.amplitudes, np.full((2, 3), 0.1), rtol=1e-15)
    np.testing.assert_allclose(ref.phases, [[0, 0, 0], [0, 0.7, 1.4]], rtol=1e-15)
    assert ref.frequencies.tolist() == [[0.2, 0.5, 1.0]] * 2 and ref.ramp == 0.5
    np.testing.assert_array_equal(ref.center, [0.0, 0.0])
    # the reach is checked against the limits minus the margin: 0.3 rad does not fit in +-0.25
    with pytest.raises(ConfigError, match="joint 1 leaves"):
        ReferenceSpec(kind="sines", margin=0.75).build(_model([(-1.0, 1.0), (-2.0, 2.0)]))


def test_spec_on_a_model_with_a_continuous_joint():
    model = _model([(-1.0, 1.0), None], continuous=(1,))
    ref = ReferenceSpec(amplitude=(0.3,), moves=1).build(model)
    assert isinstance(ref, ConfigurationReference) and ref.nq == 3
    # home 0 on both (the continuous joint is unbounded), then +0.3 and -0.3
    np.testing.assert_allclose(ref.angles.waypoints, [[0, 0], [0.3, -0.3]], atol=1e-15)


def test_spec_table_round_trip():
    spec = ReferenceSpec(kind="sines", home=(0.1, 0.2), waypoints=((1.0, 2.0),), moves=2)
    d = spec.to_dict()
    assert d["type"] == "spec" and d["waypoints"] == [[1.0, 2.0]] and d["home"] == (0.1, 0.2)
    assert set(d) == {"type", *(f.name for f in dataclasses.fields(ReferenceSpec))}
    # a JSON round trip turns tuples into lists: reference_from_dict turns them back
    assert reference_from_dict(json.loads(json.dumps(d))) == spec


def test_reference_from_dict_refusals():
    for bad in ([1.0], {"kind": "quintic"}):
        with pytest.raises(ConfigError, match="^reference must be a table with a 'type'"):
            reference_from_dict(bad)
    with pytest.raises(
        ConfigError,
        match="^reference type 'spline' is unknown; choose one of "
        "\\['quintic', 'ramp_dwell', 'sum_of_sines'\\] or 'spec'",
    ):
        reference_from_dict({"type": "spline"})
    for kind in REFERENCE_KINDS:
        with pytest.raises(ConfigError, match=f"^reference of type '{kind}': missing or bad field"):
            reference_from_dict({"type": kind})
    with pytest.raises(ConfigError, match="^reference of type 'ramp_dwell': missing or bad field"):
        reference_from_dict({"type": "ramp_dwell", "q0": [0.0], "moves": [{"start": 0.0}]})


def test_fields_are_stored_converted():
    assert type(Move(0, 2, (1.0,), 1).blend) is float
    s = ReferenceSpec(frequencies=[0.2], dwell=1, margin=0)
    assert s.frequencies == (0.2,) and type(s.dwell) is float and type(s.margin) is float
    # constructor defaults: 1 s moves and dwells, 1 s fade-in
    ref = QuinticPointToPoint(WAYPOINTS)
    assert ref.move_time.tolist() == [1.0, 1.0] and ref.dwell == 1.0
    assert SumOfSines(CENTER, AMPS, FREQS).ramp == 1.0


def test_ramp_edges_take_the_constant_velocity_side():
    # start 1 s, duration 1 s, blend 0.25 s (all exact in binary): the blends are the open
    # intervals (1, 1.25) and (1.75, 2); at their edges the velocity is 0 or V, a = j = 0
    V = 0.5
    ref = RampDwellReference((0.0,), [Move(1.0, 1.0, (V,), 0.25)])
    for t, v in ((1.0, 0.0), (1.25, V), (1.75, V), (2.0, 0.0)):
        _, qd, qdd, qddd = (float(a[0]) for a in ref.sample(t))
        assert (qd, qdd, qddd) == (v, 0.0, 0.0), t
    # without moves the reference holds q0, one row per time
    q, qd, _, _ = RampDwellReference((0.1, 0.2), []).sample(np.arange(3.0))
    assert q.shape == (3, 2) and qd.shape == (3, 2)


def test_quintic_segment_kinds_and_rest_shapes():
    ref = QuinticPointToPoint(WAYPOINTS, MOVE_TIME, DWELL)
    assert [k for k, _, _ in ref.segments()] == ["dwell", "move", "dwell", "move", "dwell"]
    _, qd, qdd, qddd = QuinticPointToPoint([(0.3, -0.1)]).sample(np.array([0.0, 5.0]))
    for a in (qd, qdd, qddd):
        assert a.shape == (2, 2) and a.dtype == np.float64


def test_limits_name_the_joint_not_the_waypoint():
    # joint 3 leaves at waypoint 2; joint 2 leaves its upper limit at waypoint 1
    with pytest.raises(ConfigError, match="joint 3 leaves its limits \\[-0.5, inf\\]"):
        QuinticPointToPoint([(0.0, 0.0, 0.0), (0.0, 0.0, -1.0)], lower=(-0.5,) * 3)
    with pytest.raises(ConfigError, match="joint 2 leaves its limits \\[-inf, 0.4\\]"):
        QuinticPointToPoint(WAYPOINTS, upper=(1.0, 0.4))
    with pytest.raises(
        ConfigError, match="^SumOfSines \\(center \\+- sum of \\|amplitudes\\|\\): joint 1 leaves"
    ):
        SumOfSines(CENTER, AMPS, FREQS, upper=(0.5, 1.0))


def test_sines_are_at_rest_at_and_before_zero():
    ref = SumOfSines(CENTER, AMPS, FREQS, PHASES, RAMP)
    for t in (0.0, -0.5):
        q, qd, qdd, qddd = ref.sample(t)
        np.testing.assert_array_equal(q, CENTER)
        assert not np.any(qd) and not np.any(qdd) and not np.any(qddd)


def test_spec_home_below_zero_and_sines_limits_on_both_sides():
    # limits [-2, -1], amplitude 0.3, no margin: home in [-1.7, -1.3]; 0 is clipped to -1.3
    ref = ReferenceSpec(amplitude=(0.3,), moves=1, margin=0.0).build(_model([(-2.0, -1.0)]))
    np.testing.assert_allclose(ref.waypoints[0], [-1.3], atol=1e-15)
    for home in (-0.9, 0.9):  # +-0.3 around +-0.9 leaves [-0.95, 0.95] on one side only
        with pytest.raises(ConfigError, match="joint 1 leaves"):
            ReferenceSpec(kind="sines", home=(home,)).build(_model([(-1.0, 1.0)]))
    for field in ("home", "waypoints"):
        kwargs = {"home": (0.0, 0.0)} if field == "home" else {"waypoints": ((0.0, 0.0),)}
        with pytest.raises(ConfigError, match=f"^ReferenceSpec.{field} has 2 entries"):
            ReferenceSpec(**kwargs).build(_model(LIMITS))


def test_spec_from_a_partial_table_takes_the_defaults():
    assert reference_from_dict({"type": "spec", "kind": "sines"}) == ReferenceSpec(kind="sines")


def _ramp_by_hand(q0, moves, t):
    """q, q', q'', q''' of dwells and blended ramps, move by move from the blend's closed form:
    over a blend in, x = tau / tb, v = V (3x^2 - 2x^3), so q gains V tb (x^3 - x^4 / 2); at
    cruise q has gained V (tb / 2 + tau - tb); over the blend out, w = (D - tau) / tb, it lacks
    V tb (w^3 - w^4 / 2) of the full V (D - tb)."""
    out = [np.tile(np.asarray(q0, float), (t.size, 1))] + [np.zeros((t.size, len(q0)))] * 3
    for m in moves:
        V, tb, D = np.asarray(m.velocity), m.blend, m.duration
        tau = (t - m.start)[:, None]
        x, w = tau / tb, (D - tau) / tb
        blend_in, cruise = (tau > 0) & (tau < tb), (tau >= tb) & (tau <= D - tb)
        blend_out, done = (tau > D - tb) & (tau < D), tau >= D
        pos = np.select(
            [blend_in, cruise, blend_out, done],
            [
                V * tb * (x**3 - x**4 / 2),
                V * (tau - tb / 2),
                V * (D - tb) - V * tb * (w**3 - w**4 / 2),
                V * (D - tb),
            ],
        )
        vel = np.select(
            [blend_in, cruise, blend_out], [V * (3 * x**2 - 2 * x**3), V, V * (3 * w**2 - 2 * w**3)]
        )
        acc = np.select(
            [blend_in, blend_out], [V / tb * (6 * x - 6 * x**2), -V / tb * (6 * w - 6 * w**2)]
        )
        jerk = np.select(
            [blend_in, blend_out], [V / tb**2 * (6 - 12 * x), V / tb**2 * (6 - 12 * w)]
        )
        out = [a + b for a, b in zip(out, (pos, vel, acc, jerk), strict=True)]
    return out


@pytest.mark.parametrize("in_order", [True, False])
def test_ramp_dwell_many_moves_against_the_closed_form(in_order):
    """Twenty moves sampled at unsorted times (and at every blend edge and its neighbours): the
    values match the closed form; in order, the bisection path gives the move-by-move sums bit
    for bit; out of order (or overlapping) the move-by-move sums are used."""
    rng = np.random.default_rng(3)
    moves = [
        Move(
            2.0 * k,
            1.0 + 0.5 * (k % 2),
            (0.3 * (-1) ** k, -0.1, 0.0 if k % 3 else -0.0),
            0.1 + 0.05 * (k % 3),
        )
        for k in range(20)
    ]
    if not in_order:
        moves = moves[::-1] + [Move(0.5, 1.0, (1.0, 0.0, -0.0), 0.2)]
    q0 = (0.1, -0.0, -0.0)  # signed zeros: the sums keep the loop's sign of zero
    ref = RampDwellReference(q0, moves)
    edges = np.array(
        [
            e
            for m in moves
            for e in (
                m.start,
                m.start + m.blend,
                m.start + m.duration - m.blend,
                m.start + m.duration,
            )
        ]
    )
    t = np.concatenate(
        [rng.uniform(-1.0, 45.0, 600), edges, np.nextafter(edges, -1e9), np.nextafter(edges, 1e9)]
    )
    rng.shuffle(t)
    got = ref.sample(t)
    # |V| <= 1 rad/s, tb >= 0.1 s: |q| <= 0.1 + 21 x 1.5 rad, |q'| <= 1 rad/s, |q''| <= 6 |V| / tb
    # = 60 rad/s^2, |q'''| <= 6 |V| / tb^2 = 600 rad/s^3; the rounding of ~21 terms of a few eps
    scale = (32.0, 1.0, 60.0, 600.0)
    for k, (a, b) in enumerate(zip(got, _ramp_by_hand(q0, moves, t), strict=True)):
        np.testing.assert_allclose(a, b, rtol=0, atol=100 * EPS * scale[k], err_msg=str(k))
    fast = ref._sample_in_order(t)
    assert (fast is not None) == in_order
    if in_order:
        each = ref._sample_each_move(t)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(fast, each, strict=True))
        assert all(a.tobytes() == b.tobytes() for a, b in zip(got, each, strict=True))


def test_ramp_dwell_with_only_its_last_two_moves_overlapping_against_the_closed_form():
    """Moves 0 and 1 follow one another, moves 1 and 2 overlap (their terms add): the values
    are the closed-form sums at every sample, inside the overlap too."""
    moves = [
        Move(0.0, 1.0, (0.4, -0.2), 0.1),
        Move(2.0, 1.0, (-0.3, 0.5), 0.2),
        Move(2.5, 1.5, (0.2, 0.1), 0.25),
    ]
    q0 = (0.1, -0.2)
    ref = RampDwellReference(q0, moves)
    t = np.random.default_rng(5).uniform(-0.5, 5.0, 400)
    # |q| <= 1 rad, |q'| <= 1 rad/s, |q''| <= 6 x 0.5 / 0.2 x 2, |q'''| <= 6 x 0.5 / 0.04 x 2
    scale = (1.0, 1.0, 30.0, 150.0)
    for k, (a, b) in enumerate(zip(ref.sample(t), _ramp_by_hand(q0, moves, t), strict=True)):
        np.testing.assert_allclose(a, b, rtol=0, atol=100 * EPS * scale[k], err_msg=str(k))
    inside = (t > 2.5) & (t < 3.0)
    assert inside.sum() > 10  # samples where both moves are under way


def test_ramp_dwell_at_infinite_and_nan_times():
    """t = -inf: at q0 at rest; t = +inf: every move done, q0 + sum V (D - tb) at rest; t = nan
    gives nan; a finite time beside them is its value alone."""
    ref = RampDwellReference((0.1, -0.2), MOVES)
    q, qd, qdd, qddd = ref.sample(np.array([-np.inf, 1.1, np.nan, np.inf]))
    done = np.array([0.1, -0.2]) + sum(np.array(m.velocity) * (m.duration - m.blend) for m in MOVES)
    np.testing.assert_array_equal(q[0], [0.1, -0.2])
    np.testing.assert_allclose(q[3], done, rtol=0, atol=1e-14)
    for a in (qd, qdd, qddd):
        np.testing.assert_array_equal(a[[0, 3]], 0.0)
    assert all(np.isnan(a[2]).all() for a in (q, qd, qdd, qddd))
    alone = ref.sample(1.1)
    for a, b in zip((q, qd, qdd, qddd), alone, strict=True):
        np.testing.assert_array_equal(a[1], b)
