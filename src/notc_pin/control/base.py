"""Controllers: one small interface, the paper's PD + FFC + computed-torque law, and NOTC.

A controller is called once per control period with the measured joint state and returns the
motor voltages [V], held constant (zero-order hold) until the next call. It reports named
signals (per joint arrays, SI) in ``self.signals`` for the result log.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import numpy as np

from notc_pin.errors import ConfigError


class Controller(ABC):
    """Interface of every controller.

    Attributes:
        nv: number of joints.
        signal_names: names of the per-joint signals in ``signals`` (each shape (nv,)).
        scalar_signal_names: names of scalar signals in ``signals`` (each shape (1,)).
        compensation_signals: voltages [V] that compensate the load torque (summed, times the
            true K_m/R, they give the compensating motor torque of the paper's Figs. 7-8).
        applied_under_ideal_drive: the loop calls ``applied(voltage)`` after every ``step``
            also without a drive or a delay (the voltage is then the command): for controllers
            that learn from the applied voltage. With a drive or a delay every ``applied`` is
            called (:func:`notc_pin.sim.simulate`).
    """

    nv: int
    batch: int | None = None
    """Runs advanced together: None for one run (arrays of shape (nv,)), else B (shape (B, nv))."""
    signal_names: tuple[str, ...] = ()
    scalar_signal_names: tuple[str, ...] = ()
    compensation_signals: tuple[str, ...] = ()
    applied_under_ideal_drive: bool = False

    def __init__(self, nv: int | None = None) -> None:
        """With ``nv`` (joints), set ``self.nv`` and allocate ``self.signals``: one zero array of
        shape (nv,) per name of ``signal_names`` and of shape (1,) per ``scalar_signal_names``."""
        self.signals: dict[str, np.ndarray] = {}
        if nv is not None:
            self.nv = int(nv)
            self._init_signals()

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading shape of every per-run array: () for one run, (B,) for a batch of B."""
        return () if self.batch is None else (self.batch,)

    def _init_signals(self) -> None:
        bs = self.batch_shape
        self.signals = {name: np.zeros((*bs, self.nv)) for name in self.signal_names}
        self.signals.update({name: np.zeros((*bs, 1)) for name in self.scalar_signal_names})

    @classmethod
    def stack(cls, controllers: Sequence[Controller]) -> Controller:
        """One controller advancing the runs of ``controllers`` (same type and structure) in
        lockstep: ``step`` takes q, v of shape (B, nv) and returns (B, nv) [V], ``signals`` have
        shape (B, nv) / (B, 1). Per-run parameters (gains, learning rates, seeds) may differ.
        Controllers that do not support it refuse with a :class:`ConfigError`."""
        raise ConfigError(
            f"{cls.__name__} does not run in a batch; run these runs one by one "
            "(sweep --engine pool)"
        )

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


def stacked(values: Sequence) -> np.ndarray:
    """Per-run values as one array with the runs on a new first axis: scalars give (B, 1),
    arrays of shape s give (B, *s), so each broadcasts against per-run arrays (B, nv)."""
    arr = np.stack([np.asarray(v, dtype=float) for v in values])
    return arr.reshape(len(values), 1) if arr.ndim == 1 else arr


def require_same(items: Sequence, what: str, key: Callable = lambda x: x) -> None:
    """Refuse (one-line :class:`ConfigError`) a batch whose runs differ in ``what``."""
    first = key(items[0])
    for i, item in enumerate(items[1:], start=1):
        other = key(item)
        same = first is other or _equal(first, other)
        if not same:
            raise ConfigError(
                f"runs of a batch must share {what}; run {i} differs from run 0 "
                "(group the runs by it, or run them one by one)"
            )


def _equal(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    return bool(a == b)
