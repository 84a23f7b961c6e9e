"""Controllers: one small interface, the paper's PD + FFC + computed-torque law, and NOTC.

A controller is called once per control period with the measured joint state and returns the
motor voltages [V], held constant (zero-order hold) until the next call. It reports named
signals (per joint arrays, SI) in ``self.signals`` for the result log.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Controller(ABC):
    """Interface of every controller.

    Attributes:
        nv: number of joints.
        signal_names: names of the per-joint signals in ``signals`` (each shape (nv,)).
        scalar_signal_names: names of scalar signals in ``signals`` (each shape (1,)).
        compensation_signals: voltages [V] that compensate the load torque (summed, times the
            true K_m/R, they give the compensating motor torque of the paper's Figs. 7-8).
    """

    nv: int
    signal_names: tuple[str, ...] = ()
    scalar_signal_names: tuple[str, ...] = ()
    compensation_signals: tuple[str, ...] = ()

    def __init__(self, nv: int | None = None) -> None:
        """With ``nv`` (joints), set ``self.nv`` and allocate ``self.signals``: one zero array of
        shape (nv,) per name of ``signal_names`` and of shape (1,) per ``scalar_signal_names``."""
        self.signals: dict[str, np.ndarray] = {}
        if nv is not None:
            self.nv = int(nv)
            self._init_signals()

    def _init_signals(self) -> None:
        self.signals = {name: np.zeros(self.nv) for name in self.signal_names}
        self.signals.update({name: np.zeros(1) for name in self.scalar_signal_names})

    def prepare(self, times: np.ndarray) -> None:  # noqa: B027 (optional hook)
        """Optional: precompute what depends only on time along the control grid ``times`` [s]
        (e.g. the reference and feedforward terms), called once by the simulation before the run.
        ``step`` must still accept any t; the default does nothing."""

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial internal state (integrators, network weights)."""

    @abstractmethod
    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Motor voltages [V] for measured q [rad], v [rad/s] (joint side) at time t [s].

        The returned array may be reused by the next call; q and v must not be modified."""

    def get_state(self) -> np.ndarray:
        """The internal state that carries over between steps (integrators, weights,
        estimates) as one flat array (a copy); empty for a static law."""
        return np.zeros(0)

    def set_state(self, state: np.ndarray) -> None:  # noqa: B027 (static law: nothing to set)
        """Restore a state of :meth:`get_state`."""

    def describe(self) -> dict:
        """JSON-friendly description of the controller and its parameters."""
        return {"type": type(self).__name__}
