"""The Controller interface: the signal arrays it allocates, its default hooks, and that a
controller must implement reset and step (control.base)."""

from __future__ import annotations

import numpy as np
import pytest

from notc_pin.control import Controller


class Minimal(Controller):
    signal_names = ("a", "b")
    scalar_signal_names = ("s",)

    def reset(self) -> None:
        pass

    def step(self, t, q, v):
        return np.zeros(self.nv)


def test_nv_allocates_one_zero_array_per_signal():
    ctl = Minimal(3)
    assert ctl.nv == 3 and isinstance(ctl.nv, int)
    assert set(ctl.signals) == {"a", "b", "s"}
    for name in ("a", "b"):
        np.testing.assert_array_equal(ctl.signals[name], np.zeros(3))
    np.testing.assert_array_equal(ctl.signals["s"], np.zeros(1))
    # separate arrays: writing one signal leaves the others alone
    ctl.signals["a"][:] = 1.0
    np.testing.assert_array_equal(ctl.signals["b"], np.zeros(3))


def test_nv_from_a_numpy_integer_is_a_python_int():
    ctl = Minimal(np.int64(2))
    assert type(ctl.nv) is int and ctl.nv == 2
    assert ctl.signals["a"].shape == (2,)


def test_without_nv_nothing_is_allocated():
    """A subclass that learns its size later sets nv itself and calls _init_signals."""
    ctl = Minimal()
    assert ctl.signals == {}
    assert not hasattr(ctl, "nv")
    ctl.nv = 4
    ctl._init_signals()
    assert ctl.signals["b"].shape == (4,) and ctl.signals["s"].shape == (1,)


def test_default_hooks():
    ctl = Minimal(2)
    ctl.signals["a"][:] = (1.0, 2.0)
    assert ctl.prepare(np.arange(5) * 1e-3) is None
    state = ctl.get_state()
    assert isinstance(state, np.ndarray) and state.shape == (0,)
    assert ctl.set_state(state) is None
    np.testing.assert_array_equal(ctl.signals["a"], (1.0, 2.0))  # the hooks touch nothing
    assert ctl.describe() == {"type": "Minimal"}


def test_reset_and_step_are_required():
    class NoStep(Controller):
        def reset(self) -> None:
            pass

    class NoReset(Controller):
        def step(self, t, q, v):
            return np.zeros(1)

    for cls in (NoStep, NoReset, Controller):
        with pytest.raises(TypeError, match="abstract"):
            cls(1)
