"""Desired joint trajectories with derivatives up to jerk (joint side: rad, rad/s, rad/s^2, rad/s^3)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from bisect import bisect_left
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from notc_pin.errors import (
    ConfigError,
    check_finite,
    check_nonnegative,
    check_positive,
    check_vector,
)


class Reference(ABC):
    """A desired motion q_d(t) of ``nq`` joints."""

    nq: int

    @abstractmethod
    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, ...]:
        """(q_d, qd_d, qdd_d, qddd_d) at time(s) ``t`` [s]; each shape (nq,) or (len(t), nq)."""

    def sample_grid(self, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """Like :meth:`sample` for a 1-D array of times; each result has shape (len(times), nq)."""
        return self.sample(np.asarray(times, dtype=float).reshape(-1))

    kind: str = ""

    def to_dict(self) -> dict:
        """JSON-friendly description, inverse of :func:`reference_from_dict` (``type`` + fields)."""
        raise ConfigError(f"{type(self).__name__} cannot be described as a table")


@dataclass(frozen=True)
class Move:
    """A constant-velocity move with smooth velocity blends at both ends.

    Attributes:
        start: start time [s].
        duration: total duration including both blends [s].
        velocity: cruise joint velocity per joint [rad/s].
        blend: duration of each blend [s]; velocity follows v (3x^2 - 2x^3), so the acceleration
            is continuous. The move displaces each joint by velocity * (duration - blend).
    """

    start: float
    duration: float
    velocity: tuple[float, ...]
    blend: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", check_finite("Move.start", self.start))
        object.__setattr__(self, "duration", check_positive("Move.duration", self.duration))
        object.__setattr__(self, "blend", check_positive("Move.blend", self.blend))
        object.__setattr__(self, "velocity", check_vector("Move.velocity", self.velocity))
        if 2 * self.blend > self.duration:
            raise ConfigError(
                f"Move.blend={self.blend} s must be at most half of Move.duration={self.duration} s"
            )


def _blend_profile(x: np.ndarray) -> tuple[np.ndarray, ...]:
    """Integral, value, first and second derivative of s(x) = 3x^2 - 2x^3 on [0, 1]."""
    return x**3 - 0.5 * x**4, 3 * x**2 - 2 * x**3, 6 * x - 6 * x**2, 6 - 12 * x


def _move_terms(mv: Move, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """A move's terms at the times ``tau`` [s] after its start ((k, 1) array): the position
    from its blends and from its cruise [rad], the velocity, acceleration and jerk."""
    V = np.asarray(mv.velocity)
    tb, D = mv.blend, mv.duration
    # blend in
    x = np.clip(tau / tb, 0.0, 1.0)
    i_in, s_in, ds_in, dds_in = _blend_profile(x)
    active_in = (tau > 0) & (tau < tb)
    # cruise
    cruise = np.clip(tau - tb, 0.0, D - 2 * tb)
    active_cr = (tau >= tb) & (tau <= D - tb)
    # blend out, w = (D - tau)/tb from 1 to 0
    w = np.clip((D - tau) / tb, 0.0, 1.0)
    i_w, s_w, ds_w, dds_w = _blend_profile(w)
    active_out = (tau > D - tb) & (tau < D)
    out_disp = 0.5 - i_w  # integral of s from w to 1
    return (
        V * tb * (i_in + out_disp),
        V * cruise,
        V * (s_in * active_in + active_cr + s_w * active_out),
        V / tb * (ds_in * active_in - ds_w * active_out),
        V / tb**2 * (dds_in * active_in + dds_w * active_out),
    )


def _add_zeros(x: np.ndarray, all_negative: np.ndarray) -> np.ndarray:
    """``x`` plus a run of signed zeros (IEEE: x unchanged, a zero stays -0.0 only when it is
    -0.0 and every added zero is -0.0): ``all_negative`` per column."""
    return np.where((x == 0) & ~(np.signbit(x) & all_negative), 0.0, x)


class RampDwellReference(Reference):
    """Dwells joined by blended constant-velocity ramps (the paper's reference)."""

    kind = "ramp_dwell"

    def __init__(self, q0: Sequence[float], moves: Sequence[Move]) -> None:
        self.q0 = np.array(check_vector("RampDwellReference.q0", q0))
        self.nq = self.q0.size
        self.moves = tuple(moves)
        for k, mv in enumerate(self.moves):
            if len(mv.velocity) != self.nq:
                raise ConfigError(
                    f"move {k} has {len(mv.velocity)} velocities; the reference has {self.nq} joints"
                )

    def to_dict(self) -> dict:
        moves = [
            {
                "start": m.start,
                "duration": m.duration,
                "velocity": list(m.velocity),
                "blend": m.blend,
            }
            for m in self.moves
        ]
        return {"type": self.kind, "q0": self.q0.tolist(), "moves": moves}

    @classmethod
    def from_dict(cls, data: dict) -> RampDwellReference:
        moves = [
            Move(m["start"], m["duration"], tuple(m["velocity"]), m.get("blend", 0.05))
            for m in data.get("moves", [])
        ]
        return cls(tuple(data["q0"]), moves)

    def sample(self, t):
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        tt = t_arr.reshape(-1)
        out = self._sample_in_order(tt) if np.all(np.isfinite(tt)) else None
        if out is None:
            out = self._sample_each_move(tt)
        if scalar:
            return tuple(a[0] for a in out)
        return out

    def _sample_each_move(self, tt: np.ndarray) -> tuple[np.ndarray, ...]:
        """Every move's terms at every time, summed in the moves' order: O(moves x samples)."""
        tt = tt.reshape(-1, 1)
        q = np.tile(self.q0, (tt.shape[0], 1))
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        qddd = np.zeros_like(q)
        for mv in self.moves:
            dq_blends, dq_cruise, dqd, dqdd, dqddd = _move_terms(mv, tt - mv.start)
            q = q + dq_blends + dq_cruise
            qd = qd + dqd
            qdd = qdd + dqdd
            qddd = qddd + dqddd
        return q, qd, qdd, qddd

    def _sample_in_order(self, tt: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """The same sums, bit for bit, in O(samples log samples + moves log samples), when the
        moves follow one another at the sampled times (None otherwise).

        Sorted by time, the samples where move k is under way (started, not finished) form a
        slice [lo_k, hi_k), found by bisection with the same floating-point tests as
        :func:`_move_terms`. When the slices are in the moves' order and disjoint, each sample
        sees finished moves, then at most one under way, then moves not started: the finished
        ones give constant terms (their running sum is kept per move), the ones not started
        give signed zeros, which only set the sign of a zero sum."""
        moves = self.moves
        if not moves:
            return None
        order = np.argsort(tt, kind="stable")
        ts = tt[order]
        lo, hi = [], []
        for mv in moves:
            s, D, end_cruise = mv.start, mv.duration, mv.duration - mv.blend
            lo.append(bisect_left(ts, True, key=lambda t, s=s: t - s > 0))
            hi.append(bisect_left(ts, True, key=lambda t, s=s: t - s >= D and t - s > end_cruise))
        if any(hi[k] > lo[k + 1] for k in range(len(moves) - 1)):
            return None
        tables = self._in_order_tables()
        if tables is None:
            return None
        prefix, neg = tables
        n = ts.size
        outs = [np.empty((n, self.nq)) for _ in range(4)]
        bounds = [0, *hi]
        for k in range(len(moves) + 1):  # the dwell before move k (or after the last)
            a, b = bounds[k], lo[k] if k < len(moves) else n
            for i in range(4):
                outs[i][a:b] = _add_zeros(prefix[k][i], neg[k][i])
        for k, mv in enumerate(moves):  # move k under way
            if lo[k] == hi[k]:
                continue
            tau = ts[lo[k] : hi[k]].reshape(-1, 1) - mv.start
            terms = _move_terms(mv, tau)
            sums = (
                prefix[k][0] + terms[0] + terms[1],
                *(p + d for p, d in zip(prefix[k][1:], terms[2:], strict=True)),
            )
            for i in range(4):
                outs[i][lo[k] : hi[k]] = _add_zeros(sums[i], neg[k + 1][i])
        result = []
        for a in outs:
            back = np.empty_like(a)
            back[order] = a
            result.append(back)
        return tuple(result)

    def _in_order_tables(self):
        """Per move k: the sums (q, qd, qdd, qddd) over the moves before k, all finished, and
        per signal whether every term of the moves from k on, not started, is -0.0."""
        if getattr(self, "_tables", None) is None:
            # at tau = +inf (-inf) every clip saturates as after the end (before the start)
            done = [_move_terms(mv, np.array([[np.inf]])) for mv in self.moves]
            idle = [_move_terms(mv, np.array([[-np.inf]])) for mv in self.moves]
            prefix = [(self.q0, *(np.zeros(self.nq) for _ in range(3)))]
            for d in done:
                p = prefix[-1]
                prefix.append(
                    (
                        p[0] + d[0][0] + d[1][0],
                        *(x + y[0] for x, y in zip(p[1:], d[2:], strict=True)),
                    )
                )
            neg = [tuple(np.ones(self.nq, dtype=bool) for _ in range(4))]
            for z in reversed(idle):
                if any(np.any(x != 0) for x in z):  # cannot happen: then sum every move
                    return None
                signs = (
                    np.signbit(z[0][0]) & np.signbit(z[1][0]),
                    *(np.signbit(x[0]) for x in z[2:]),
                )
                neg.append(tuple(a & b for a, b in zip(signs, neg[-1], strict=True)))
            self._tables = (prefix, neg[::-1])
        return self._tables


def paper_reference() -> RampDwellReference:
    """The paper's reference: from q = 0, two moves of both joints at -0.048 rad/s,
    each 1.5 s long with 0.05 s blends, starting at 1.5 s and 6.5 s."""
    v = (-0.048, -0.048)
    return RampDwellReference(
        q0=(0.0, 0.0),
        moves=(Move(1.5, 1.5, v, 0.05), Move(6.5, 1.5, v, 0.05)),
    )


def _quintic(x: np.ndarray) -> tuple[np.ndarray, ...]:
    """s(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1] and its first three derivatives (rest-to-rest)."""
    s = x**3 * (10 - 15 * x + 6 * x**2)
    ds = 30 * x**2 * (1 - x) ** 2
    dds = 60 * x * (1 - x) * (1 - 2 * x)
    ddds = 60 * (1 - 6 * x + 6 * x**2)
    return s, ds, dds, ddds


def _check_limits(
    name: str, q: np.ndarray, lower: Sequence[float] | None, upper: Sequence[float] | None
):
    """ConfigError naming the joint (index) when a position is outside [lower, upper]."""
    if lower is None and upper is None:
        return
    q = np.atleast_2d(q)
    lo = np.full(q.shape[1], -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(q.shape[1], np.inf) if upper is None else np.asarray(upper, dtype=float)
    if lo.size != q.shape[1] or hi.size != q.shape[1]:
        raise ConfigError(
            f"{name}: joint limits have {lo.size}/{hi.size} entries, the reference has "
            f"{q.shape[1]} joints"
        )
    bad_lo = np.flatnonzero(np.any(q < lo - 1e-12, axis=0))
    bad_hi = np.flatnonzero(np.any(q > hi + 1e-12, axis=0))
    for j in (*bad_lo, *bad_hi):
        raise ConfigError(
            f"{name}: joint {int(j) + 1} leaves its limits [{lo[j]:.4g}, {hi[j]:.4g}] rad "
            f"(reaches {q[:, j].min():.4g} .. {q[:, j].max():.4g} rad)"
        )


class QuinticPointToPoint(Reference):
    """Point-to-point motion through waypoints: quintic (rest-to-rest) moves separated by dwells.

    The reference holds ``waypoints[0]`` for ``dwell`` [s], moves to ``waypoints[1]`` in
    ``move_time`` [s] along a quintic (zero velocity and acceleration at both ends), holds it for
    ``dwell`` [s], and so on; after the last waypoint it holds. Positions in rad (joint side).

    Args:
        waypoints: (k, nq) joint positions [rad], k >= 1.
        move_time: duration of each move [s] (> 0), scalar or one per move.
        dwell: duration of each dwell [s] (>= 0), scalar; the first dwell starts at t = 0.
        lower, upper: joint limits [rad]; waypoints outside raise ConfigError (a quintic between
            two in-limit points stays between them, so the whole motion is then inside).
    """

    kind = "quintic"

    def __init__(
        self,
        waypoints: Sequence[Sequence[float]],
        move_time: float | Sequence[float] = 1.0,
        dwell: float = 1.0,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
    ) -> None:
        try:
            wp = np.array(waypoints, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(
                f"QuinticPointToPoint.waypoints must be a (k, nq) table of numbers, got {waypoints!r}"
            ) from None
        if wp.ndim != 2 or wp.shape[0] < 1 or not np.all(np.isfinite(wp)):
            raise ConfigError(
                "QuinticPointToPoint.waypoints must be a non-empty (k, nq) table of finite "
                f"numbers [rad], got shape {wp.shape}"
            )
        self.waypoints = wp
        self.nq = wp.shape[1]
        n_moves = wp.shape[0] - 1
        mt = np.atleast_1d(np.asarray(move_time, dtype=float))
        if mt.size == 1:
            mt = np.full(max(n_moves, 1), mt[0])
        if mt.size != max(n_moves, 1):
            raise ConfigError(
                f"QuinticPointToPoint.move_time has {mt.size} entries for {n_moves} moves"
            )
        for k, m in enumerate(mt):
            check_positive(f"QuinticPointToPoint.move_time[{k}] [s]", m)
        self.move_time = mt[:n_moves]
        d = check_finite("QuinticPointToPoint.dwell [s]", dwell)
        if d < 0:
            raise ConfigError(f"QuinticPointToPoint.dwell must be >= 0 s, got {dwell!r}")
        self.dwell = d
        _check_limits("QuinticPointToPoint.waypoints", wp, lower, upper)
        # move k starts at dwell*(k+1) + sum(move_time[:k])
        self.starts = np.array(
            [d * (k + 1) + float(np.sum(self.move_time[:k])) for k in range(n_moves)]
        )

    def to_dict(self) -> dict:
        return {
            "type": self.kind,
            "waypoints": self.waypoints.tolist(),
            "move_time": self.move_time.tolist() or [1.0],
            "dwell": self.dwell,
        }

    @classmethod
    def from_dict(cls, data: dict) -> QuinticPointToPoint:
        return cls(data["waypoints"], data.get("move_time", 1.0), data.get("dwell", 1.0))

    @property
    def end_time(self) -> float:
        """Time [s] the last move ends (the reference then holds the last waypoint)."""
        if self.move_time.size == 0:
            return 0.0
        return float(self.starts[-1] + self.move_time[-1])

    def segments(self) -> list[tuple[str, float, float]]:
        """(kind, t0, t1) of every dwell ("dwell") and move ("move") [s], the last dwell open-ended
        up to t1 = end_time + dwell."""
        out = []
        t = 0.0
        for k in range(self.move_time.size):
            out.append(("dwell", t, float(self.starts[k])))
            t = float(self.starts[k] + self.move_time[k])
            out.append(("move", float(self.starts[k]), t))
        out.append(("dwell", t, t + self.dwell))
        return out

    def sample(self, t):
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        tt = t_arr.reshape(-1, 1)
        q = np.tile(self.waypoints[0], (tt.shape[0], 1))
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        qddd = np.zeros_like(q)
        for k in range(self.move_time.size):
            T = self.move_time[k]
            delta = self.waypoints[k + 1] - self.waypoints[k]
            x = np.clip((tt - self.starts[k]) / T, 0.0, 1.0)
            inside = (x > 0.0) & (x < 1.0)
            s, ds, dds, ddds = _quintic(x)
            q = q + delta * s
            qd = qd + delta * ds / T * inside
            qdd = qdd + delta * dds / T**2 * inside
            qddd = qddd + delta * ddds / T**3 * inside
        if scalar:
            return q[0], qd[0], qdd[0], qddd[0]
        return q, qd, qdd, qddd


class SumOfSines(Reference):
    """Smooth periodic motion: q_d(t) = center + sum_k a_k sin(2 pi f_k t + phi_k), per joint,
    faded in over ``ramp`` [s] so it starts at rest at ``center`` (fade w(t) = quintic s(t/ramp)).

    Args:
        center: (nq,) centre position [rad].
        amplitudes: (nq, K) amplitudes [rad].
        frequencies: (K,) or (nq, K) frequencies [Hz] (> 0).
        phases: like amplitudes [rad] (default 0).
        ramp: fade-in time [s] (> 0).
        lower, upper: joint limits [rad]: center +- sum |a_k| must be inside, else ConfigError.
    """

    kind = "sum_of_sines"

    def __init__(
        self,
        center: Sequence[float],
        amplitudes: Sequence[Sequence[float]],
        frequencies: Sequence[float] | Sequence[Sequence[float]],
        phases: Sequence[Sequence[float]] | None = None,
        ramp: float = 1.0,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
    ) -> None:
        self.center = np.array(check_vector("SumOfSines.center [rad]", center))
        self.nq = self.center.size
        try:
            a = np.array(amplitudes, dtype=float).reshape(self.nq, -1)
        except (TypeError, ValueError):
            raise ConfigError(
                f"SumOfSines.amplitudes must be a ({self.nq}, K) table [rad], got {amplitudes!r}"
            ) from None
        K = a.shape[1]
        f = np.array(frequencies, dtype=float)
        f = np.broadcast_to(f.reshape(-1) if f.ndim <= 1 else f, (self.nq, K)).copy()
        if not np.all(np.isfinite(a)) or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ConfigError("SumOfSines: amplitudes must be finite and frequencies > 0 Hz")
        p = np.zeros((self.nq, K)) if phases is None else np.array(phases, float).reshape(a.shape)
        self.amplitudes, self.frequencies, self.phases = a, f, p
        self.ramp = check_positive("SumOfSines.ramp [s]", ramp)
        reach = np.abs(a).sum(axis=1)
        _check_limits(
            "SumOfSines (center +- sum of |amplitudes|)",
            np.stack([self.center - reach, self.center + reach]),
            lower,
            upper,
        )

    def to_dict(self) -> dict:
        return {
            "type": self.kind,
            "center": self.center.tolist(),
            "amplitudes": self.amplitudes.tolist(),
            "frequencies": self.frequencies.tolist(),
            "phases": self.phases.tolist(),
            "ramp": self.ramp,
        }

    @classmethod
    def from_dict(cls, data: dict) -> SumOfSines:
        return cls(
            data["center"],
            data["amplitudes"],
            data["frequencies"],
            data.get("phases"),
            data.get("ramp", 1.0),
        )

    def sample(self, t):
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        tt = t_arr.reshape(-1, 1, 1)  # (N, 1, 1) against (nq, K)
        w = 2 * np.pi * self.frequencies
        arg = w * tt + self.phases
        a = self.amplitudes
        y0 = (a * np.sin(arg)).sum(axis=2)
        y1 = (a * w * np.cos(arg)).sum(axis=2)
        y2 = (-a * w**2 * np.sin(arg)).sum(axis=2)
        y3 = (-a * w**3 * np.cos(arg)).sum(axis=2)
        x = np.clip(tt[:, :, 0] / self.ramp, 0.0, 1.0)
        inside = (x > 0.0) & (x < 1.0)
        s, ds, dds, ddds = _quintic(x)
        r = self.ramp
        s1, s2, s3 = ds / r * inside, dds / r**2 * inside, ddds / r**3 * inside
        q = self.center + s * y0
        qd = s1 * y0 + s * y1
        qdd = s2 * y0 + 2 * s1 * y1 + s * y2
        qddd = s3 * y0 + 3 * s2 * y1 + 3 * s1 * y2 + s * y3
        if scalar:
            return q[0], qd[0], qdd[0], qddd[0]
        return q, qd, qdd, qddd


class ConfigurationReference(Reference):
    """A reference given in joint coordinates (one angle per velocity dimension, nv) mapped onto
    a model's configuration space: q_d = pin.integrate(model, q_neutral, angle_d(t)), so
    continuous joints (nq != nv, stored as cos/sin) work. Derivatives stay in the tangent
    space (nv). For revolute/prismatic joints q_d = angle_d exactly."""

    def __init__(self, model, angles: Reference) -> None:
        import pinocchio as pin

        if angles.nq != model.nv:
            raise ConfigError(
                f"reference has {angles.nq} joint coordinates, the model has nv = {model.nv}"
            )
        self._pin = pin
        self.model = model
        self.angles = angles
        self.nq = model.nq
        self._q0 = pin.neutral(model)

    def sample(self, t):
        a, da, dda, ddda = self.angles.sample(t)
        if a.ndim == 1:
            return self._pin.integrate(self.model, self._q0, a), da, dda, ddda
        q = np.stack([self._pin.integrate(self.model, self._q0, row) for row in a])
        return q, da, dda, ddda


@dataclass(frozen=True)
class ReferenceSpec:
    """A configurable n-joint reference (TOML ``[reference]``), in joint coordinates [rad].

    Attributes:
        kind: "quintic" (point-to-point with dwells) or "sines" (sum of sines).
        home: start / centre position per joint [rad]; empty: 0, moved inside the limits by at
            least the amplitude (the limits' midpoint where they are narrower).
        waypoints: quintic: explicit waypoints after ``home`` [rad]; empty: ``moves`` automatic
            ones, home + amplitude * (+1, -1, ...) alternating per joint and per move.
        amplitude: automatic waypoint offset / sine amplitude per joint [rad] (one or nv).
        moves: number of automatic moves.
        move_time, dwell: quintic move and dwell durations [s].
        frequencies: sines: frequencies [Hz] (the k-th sine of joint j gets phase j*k*0.7 rad
            and amplitude amplitude / number of sines).
        ramp: sines fade-in [s].
        margin: distance kept from the joint limits [rad].
    """

    kind: str = "quintic"
    home: tuple[float, ...] = ()
    waypoints: tuple[tuple[float, ...], ...] = ()
    amplitude: tuple[float, ...] = (0.3,)
    moves: int = 4
    move_time: float = 1.0
    dwell: float = 1.0
    frequencies: tuple[float, ...] = (0.2, 0.5)
    ramp: float = 1.0
    margin: float = 0.05

    def __post_init__(self) -> None:
        if self.kind not in ("quintic", "sines"):
            raise ConfigError(f"ReferenceSpec.kind must be 'quintic' or 'sines', got {self.kind!r}")
        object.__setattr__(self, "home", check_vector("ReferenceSpec.home [rad]", self.home))
        object.__setattr__(
            self, "amplitude", check_vector("ReferenceSpec.amplitude [rad]", self.amplitude)
        )
        object.__setattr__(
            self, "waypoints", tuple(tuple(check_vector("waypoint", w)) for w in self.waypoints)
        )
        object.__setattr__(
            self, "frequencies", check_vector("ReferenceSpec.frequencies [Hz]", self.frequencies)
        )
        if isinstance(self.moves, bool) or not isinstance(self.moves, int) or self.moves < 1:
            raise ConfigError(f"ReferenceSpec.moves must be an integer >= 1, got {self.moves!r}")
        object.__setattr__(
            self, "move_time", check_positive("ReferenceSpec.move_time [s]", self.move_time)
        )
        object.__setattr__(self, "ramp", check_positive("ReferenceSpec.ramp [s]", self.ramp))
        object.__setattr__(self, "dwell", check_nonnegative("ReferenceSpec.dwell [s]", self.dwell))
        object.__setattr__(
            self, "margin", check_nonnegative("ReferenceSpec.margin [rad]", self.margin)
        )

    def _vec(self, name: str, v: tuple, nv: int) -> np.ndarray:
        if len(v) == 1:
            return np.full(nv, v[0])
        if len(v) != nv:
            raise ConfigError(f"ReferenceSpec.{name} has {len(v)} entries, the robot has {nv}")
        return np.array(v)

    def to_dict(self) -> dict:
        """``{"type": "spec", field: value, ...}`` (see :func:`reference_from_dict`)."""
        return {"type": "spec"} | {
            f.name: [list(w) for w in self.waypoints]
            if f.name == "waypoints"
            else getattr(self, f.name)
            for f in fields(self)
        }

    def build(self, model) -> Reference:
        """The reference for a Pinocchio model, inside its position limits (minus ``margin``);
        a :class:`ConfigurationReference` when the model has continuous joints."""
        nv = model.nv
        lo, hi = tangent_limits(model)
        lo, hi = lo + self.margin, hi - self.margin
        amp = self._vec("amplitude", self.amplitude, nv)
        if self.home:
            home = self._vec("home", self.home, nv)
        else:  # 0, moved inside the limits far enough for the amplitude (midpoint if too narrow)
            a, b = lo + np.abs(amp), hi - np.abs(amp)
            with np.errstate(invalid="ignore"):
                mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
            home = np.where(a <= b, np.clip(0.0, a, b), mid)
        if self.kind == "quintic":
            if self.waypoints:
                wp = [home, *[self._vec("waypoints", w, nv) for w in self.waypoints]]
            else:
                wp = [home]
                for k in range(self.moves):
                    sign = np.array([(-1.0) ** (k + j) for j in range(nv)])
                    wp.append(np.clip(home + amp * sign, lo, hi))
            ref = QuinticPointToPoint(wp, self.move_time, self.dwell, lo, hi)
        else:
            K = len(self.frequencies)
            A = np.outer(amp, np.ones(K)) / K
            ph = np.array([[0.7 * j * k for k in range(K)] for j in range(nv)])
            ref = SumOfSines(home, A, self.frequencies, ph, self.ramp, lo, hi)
        return ref if model.nq == nv else ConfigurationReference(model, ref)


def tangent_limits(model) -> tuple[np.ndarray, np.ndarray]:
    """Position limits per velocity dimension [rad]; +-inf for continuous joints."""
    lo, hi = np.full(model.nv, -np.inf), np.full(model.nv, np.inf)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == jm.nv:
            lo[jm.idx_v : jm.idx_v + jm.nv] = model.lowerPositionLimit[jm.idx_q : jm.idx_q + jm.nq]
            hi[jm.idx_v : jm.idx_v + jm.nv] = model.upperPositionLimit[jm.idx_q : jm.idx_q + jm.nq]
    # URDFs without limits give +-max float, some give lower = upper = 0: treat as unbounded
    empty = lo >= hi
    lo[(lo < -1e10) | empty] = -np.inf
    hi[(hi > 1e10) | empty] = np.inf
    return lo, hi


REFERENCE_KINDS: dict[str, type[Reference]] = {
    cls.kind: cls for cls in (RampDwellReference, QuinticPointToPoint, SumOfSines)
}


def reference_from_dict(data: dict) -> Reference | ReferenceSpec:
    """A reference from :meth:`Reference.to_dict`, or a :class:`ReferenceSpec` from its fields
    (``{"type": "spec", ...}``); ConfigError names an unknown type or a bad field."""
    if not isinstance(data, dict) or "type" not in data:
        raise ConfigError(f"reference must be a table with a 'type', got {data!r}")
    kind = data["type"]
    if kind == "spec":
        fields_ = {
            k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k != "type"
        }
        if "waypoints" in fields_:
            fields_["waypoints"] = tuple(tuple(w) for w in fields_["waypoints"])
        return ReferenceSpec(**fields_)
    if kind not in REFERENCE_KINDS:
        raise ConfigError(
            f"reference type {kind!r} is unknown; choose one of {sorted(REFERENCE_KINDS)} or 'spec'"
        )
    try:
        return REFERENCE_KINDS[kind].from_dict(data)
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"reference of type {kind!r}: missing or bad field {exc}") from None
