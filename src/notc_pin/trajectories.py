"""Desired joint trajectories with derivatives up to jerk (joint side: rad, rad/s, rad/s^2, rad/s^3)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError, check_finite, check_positive, check_vector


class Reference(ABC):
    """A desired motion q_d(t) of ``nq`` joints."""

    nq: int

    @abstractmethod
    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, ...]:
        """(q_d, qd_d, qdd_d, qddd_d) at time(s) ``t`` [s]; each shape (nq,) or (len(t), nq)."""

    def sample_grid(self, times: np.ndarray) -> tuple[np.ndarray, ...]:
        """Like :meth:`sample` for a 1-D array of times; each result has shape (len(times), nq)."""
        return self.sample(np.asarray(times, dtype=float).reshape(-1))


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


class RampDwellReference(Reference):
    """Dwells joined by blended constant-velocity ramps (the paper's reference, DESIGN.md s.1)."""

    def __init__(self, q0: Sequence[float], moves: Sequence[Move]) -> None:
        self.q0 = np.array(check_vector("RampDwellReference.q0", q0))
        self.nq = self.q0.size
        self.moves = tuple(moves)
        for k, mv in enumerate(self.moves):
            if len(mv.velocity) != self.nq:
                raise ConfigError(
                    f"move {k} has {len(mv.velocity)} velocities; the reference has {self.nq} joints"
                )

    def sample(self, t):
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        tt = t_arr.reshape(-1, 1)
        q = np.tile(self.q0, (tt.shape[0], 1))
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        qddd = np.zeros_like(q)
        for mv in self.moves:
            V = np.asarray(mv.velocity)
            tb, D = mv.blend, mv.duration
            tau = tt - mv.start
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
            q = q + V * tb * (i_in + out_disp) + V * cruise
            qd = qd + V * (s_in * active_in + active_cr + s_w * active_out)
            qdd = qdd + V / tb * (ds_in * active_in - ds_w * active_out)
            qddd = qddd + V / tb**2 * (dds_in * active_in + dds_w * active_out)
        if scalar:
            return q[0], qd[0], qdd[0], qddd[0]
        return q, qd, qdd, qddd


def paper_reference() -> RampDwellReference:
    """The paper's reference (DESIGN.md s.1): from q = 0, two moves of both joints at -0.048 rad/s,
    each 1.5 s long with 0.05 s blends, starting at 1.5 s and 6.5 s."""
    v = (-0.048, -0.048)
    return RampDwellReference(
        q0=(0.0, 0.0),
        moves=(Move(1.5, 1.5, v, 0.05), Move(6.5, 1.5, v, 0.05)),
    )
