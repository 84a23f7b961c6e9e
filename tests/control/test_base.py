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


def test_a_batch_has_a_leading_run_axis():
    ctl = Minimal(3)
    assert ctl.batch is None and ctl.batch_shape == ()
    ctl.batch = 4
    assert ctl.batch_shape == (4,)
    ctl._init_signals()
    assert ctl.signals["a"].shape == (4, 3) and ctl.signals["s"].shape == (4, 1)


def test_a_controller_without_a_batch_refuses_to_stack():
    from notc_pin.errors import ConfigError

    with pytest.raises(ConfigError) as info:
        Minimal.stack([Minimal(2), Minimal(2)])
    assert str(info.value) == (
        "Minimal does not run in a batch; run these runs one by one (sweep --engine pool)"
    )


def test_stacked_puts_the_runs_on_a_new_first_axis():
    from notc_pin.control.base import stacked

    s = stacked([1, 2.5, 3])
    assert s.shape == (3, 1) and s.dtype == float
    np.testing.assert_array_equal(s[:, 0], [1.0, 2.5, 3.0])
    v = stacked([(1, 2), (3, 4)])
    assert v.shape == (2, 2) and v.dtype == float
    np.testing.assert_array_equal(v, [[1.0, 2.0], [3.0, 4.0]])
    m = stacked([np.eye(2), 2 * np.eye(2)])
    assert m.shape == (2, 2, 2) and m[1, 1, 1] == 2.0
    # broadcasts against per-run rows (B, nv)
    np.testing.assert_array_equal(stacked([2.0, 3.0]) * np.ones((2, 3)), [[2.0] * 3, [3.0] * 3])


def test_require_same_names_the_first_run_that_differs():
    from notc_pin.control.base import require_same
    from notc_pin.errors import ConfigError

    require_same([1, 1.0, 1], "the value")  # equal (not identical) passes
    require_same([np.ones(2), np.ones(2)], "the gains")
    require_same(["a", "b"], "the length", key=len)
    nan = float("nan")
    require_same([nan, nan], "the object")  # the same object passes, though nan != nan
    for items, bad in (
        ([1, 1, 2, 3], 2),
        ([np.ones(2), np.ones(2), np.ones(3)], 2),  # another shape
        ([np.ones(2), np.array([1.0, 2.0])], 1),
        ([np.ones(2), 1.0], 1),  # an array against a number of another shape
        ([1.0, np.ones(2)], 1),
        ([(1, 2), (1, 3)], 1),
    ):
        with pytest.raises(ConfigError) as info:
            require_same(items, "the thing")
        assert str(info.value) == (
            f"runs of a batch must share the thing; run {bad} differs from run 0 "
            "(group the runs by it, or run them one by one)"
        )
    with pytest.raises(ConfigError, match="run 1 differs"):
        require_same(["a", "bb"], "the length", key=len)
