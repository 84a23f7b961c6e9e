"""NOTC around a stub base controller: output = base + network, and one training step of
eqs. (1)-(4) with the base's teaching signal, computed here by hand from the weights before the
step; the network's train() against finite differences of |t - y|^2 with t = y + e held fixed.

Tolerances: the hand update repeats the same few products as the code in another order, so the
two agree to a few ulps of the largest weight (rtol = 1e-13 with an absolute floor of 1e-14 is
~100x above that); for the finite differences see test_train_is_gradient_descent.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from notc_pin.control import NOTC, Controller, TwoLayerPerceptron, resolve
from notc_pin.control.notc import NOTC_SIGNALS, input_size, parse_inputs
from notc_pin.errors import ConfigError
from notc_pin.models import Move, RampDwellReference

ALPHA = 0.045


def logsig(n):
    return 1.0 / (1.0 + np.exp(-n))


class StubBase(Controller):
    """Returns a fixed voltage and logs a teaching signal ``v_pd`` that depends on t (so a stale
    or foreign teaching value fails), plus an unrelated signal ``other``."""

    signal_names = ("v_pd", "other")
    compensation_signals = ("other",)

    def __init__(self, voltage=(1.25, -0.75)) -> None:
        super().__init__()
        self.nv = 2
        self.voltage = np.array(voltage, dtype=float)
        self.steps = 0
        self._init_signals()

    @staticmethod
    def teaching_at(t: float) -> np.ndarray:
        return np.array([0.3 + 2.0 * t, -0.45 + np.sin(7.0 * t)])

    def reset(self) -> None:
        self.steps = 0

    def step(self, t, q, v):
        self.steps += 1
        self.signals["v_pd"][:] = self.teaching_at(t)
        self.signals["other"][:] = (9.0, -9.0)
        return self.voltage.copy()


def randomised_network(n_in, seed, offset=None, scale=None) -> TwoLayerPerceptron:
    """Non-zero W2, b2 (the initial W2 = 0 would make S1 = 0 and hide the hidden-layer update)."""
    net = TwoLayerPerceptron(n_in, 3, 2, ALPHA, seed=seed, input_offset=offset, input_scale=scale)
    rng = np.random.default_rng(100 + seed)
    net.W1 = rng.normal(size=net.W1.shape)
    net.b1 = rng.normal(size=net.b1.shape)
    net.W2 = rng.normal(size=net.W2.shape)
    net.b2 = rng.normal(size=net.b2.shape)
    return net


def hand_step(W1, b1, W2, b2, x, e):
    """y and the weights after one update of eqs. (1)-(4) with error e, written out."""
    a1 = logsig(W1 @ x + b1)
    y = W2 @ a1 + b2
    S2 = -2.0 * e  # (3), linear output layer
    S1 = a1 * (1.0 - a1) * (W2.T @ S2)  # (4), log-sigmoid hidden layer
    return y, (
        W1 - ALPHA * np.outer(S1, x),  # (1)
        b1 - ALPHA * S1,  # (2)
        W2 - ALPHA * np.outer(S2, a1),
        b2 - ALPHA * S2,
    )


def weights(net):
    return [p.copy() for p in (net.W1, net.b1, net.W2, net.b2)]


def ref():
    return RampDwellReference((0.1, -0.2), (Move(0.0, 2.0, (0.5, -0.3), 0.2),))


CASES = {
    # inputs, network input x as a function of (t, q, v, reference), offset, scale
    "q": ("q", lambda t, q, v, r: q, None, None),
    "q scaled": ("q", lambda t, q, v, r: q, (0.05, -0.1), (2.0, 0.5)),
    "q,dq": ("q,dq", lambda t, q, v, r: np.concatenate([q, v]), None, None),
    "q,v": ("q,v", lambda t, q, v, r: np.concatenate([q, v]), None, None),
    "dq_des,q": (
        "dq_des,q",
        lambda t, q, v, r: np.concatenate([r.sample(t)[1], q]),
        None,
        None,
    ),
    "q,dq,ddq_des": (
        "q,dq,ddq_des",
        lambda t, q, v, r: np.concatenate([q, v, r.sample(t)[2]]),
        None,
        None,
    ),
    "q_des,ddq_des": (
        "q_des,ddq_des",
        lambda t, q, v, r: np.concatenate([r.sample(t)[0], r.sample(t)[2]]),
        None,
        None,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_output_and_update_follow_eqs_1_to_4(case):
    inputs, make_x, offset, scale = CASES[case]
    r = ref()
    n_in = 2 * (inputs.count(",") + 1)
    base = StubBase()
    net = randomised_network(n_in, seed=len(case), offset=offset, scale=scale)
    notc = NOTC(base, net, teaching="v_pd", inputs=inputs, reference=r)
    rng = np.random.default_rng(7)
    for t in (0.013, 0.1, 0.35):  # several steps: each uses that step's teaching signal
        q, v = rng.normal(size=2), rng.normal(size=2)
        W1, b1, W2, b2 = weights(net)
        x = np.asarray(make_x(t, q, v, r), dtype=float)
        if offset is not None:
            x = (x - np.asarray(offset)) * np.asarray(scale)
        e = StubBase.teaching_at(t)
        y, (W1n, b1n, W2n, b2n) = hand_step(W1, b1, W2, b2, x, e)
        out = np.array(notc.step(t, q, v))
        np.testing.assert_allclose(out, base.voltage + y, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(notc.signals["v_nn"], y, rtol=1e-13, atol=1e-14)
        for name, got, want in zip(
            ("W1", "b1", "W2", "b2"), weights(net), (W1n, b1n, W2n, b2n), strict=True
        ):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-14, err_msg=name)
        # the update is not trivially small: every layer moved by far more than the tolerance
        for before, after in zip((W1, b1, W2, b2), weights(net), strict=True):
            assert np.abs(after - before).max() > 1e-4
        norm = np.sqrt(sum(np.sum(p**2) for p in (W1n, b1n, W2n, b2n)))
        assert notc.signals["nn_weight_norm"][0] == pytest.approx(norm, rel=1e-13)
    assert base.steps == 3


def test_teaching_sign_matters():
    """The update with -e differs from the update with e in every layer (a sign flip of the
    teaching signal in NOTC must fail the test above); and a step with e reduces |t - y|^2 for
    t = y + e, while -e increases it (first order, alpha small enough here)."""
    x = np.array([0.2, -0.6])
    e = StubBase.teaching_at(0.1)
    net = randomised_network(2, seed=3)
    W1, b1, W2, b2 = weights(net)
    _, plus = hand_step(W1, b1, W2, b2, x, e)
    _, minus = hand_step(W1, b1, W2, b2, x, -e)
    for a, b in zip(plus, minus, strict=True):
        assert np.abs(a - b).max() > 1e-3
    y0 = W2 @ logsig(W1 @ x + b1) + b2
    target = y0 + e
    for new, grows in ((plus, False), (minus, True)):
        y1 = new[2] @ logsig(new[0] @ x + new[1]) + new[3]
        loss0, loss1 = np.sum((target - y0) ** 2), np.sum((target - y1) ** 2)
        assert (loss1 > loss0) == grows


def test_teaching_is_the_named_base_signal():
    """teaching='other' trains on the base's 'other' signal, not on v_pd."""
    base = StubBase()
    net = randomised_network(2, seed=5)
    notc = NOTC(base, net, teaching="other", inputs="q")
    q, v = np.array([0.1, 0.2]), np.zeros(2)
    W1, b1, W2, b2 = weights(net)
    _, want = hand_step(W1, b1, W2, b2, q, np.array([9.0, -9.0]))
    notc.step(0.2, q, v)
    for got, w in zip(weights(net), want, strict=True):
        np.testing.assert_allclose(got, w, rtol=1e-13, atol=1e-14)


def test_reset_restores_the_seeded_network_and_zero_output():
    base = StubBase()
    net = TwoLayerPerceptron(2, 3, 2, ALPHA, seed=11)
    W1, b1 = net.W1.copy(), net.b1.copy()
    notc = NOTC(base, net)
    for k in range(5):
        notc.step(0.01 * k, np.array([0.3, -0.1]), np.zeros(2))
    assert np.abs(net.W2).max() > 0
    notc.reset()
    np.testing.assert_array_equal(net.W1, W1)
    np.testing.assert_array_equal(net.b1, b1)
    np.testing.assert_array_equal(net.W2, np.zeros((2, 3)))
    # W2 = b2 = 0 after reset: the first output is the base's voltage alone
    out = np.array(notc.step(0.0, np.array([0.3, -0.1]), np.zeros(2)))
    np.testing.assert_array_equal(out, base.voltage)
    assert base.steps == 1


def test_compensation_signals_include_v_nn():
    notc = NOTC(StubBase(), TwoLayerPerceptron(2, 3, 2, ALPHA))
    assert notc.compensation_signals == ("other", "v_nn")
    assert notc.signal_names == ("v_pd", "other", "v_nn")


@pytest.mark.parametrize("sizes", [(2, 3, 2), (4, 5, 2), (1, 2, 3)])
def test_train_is_gradient_descent(sizes):
    """train() (the loop's path) moves theta by -alpha dLoss/dtheta, Loss = |t - y(theta)|^2,
    t = y(theta0) + e held fixed; dLoss/dtheta by central differences of step 1e-6.

    Central differences: truncation (h^2/6)|L'''| ~ 1e-12 for O(1) derivatives, rounding
    eps |L| / h ~ 1e-10 for |L| ~ 1; atol = 1e-8 * alpha is 100x above their sum (times alpha)
    and far below the update itself (>1e-4 per entry, checked)."""
    n_in, n_h, n_out = sizes
    rng = np.random.default_rng(sum(sizes))
    net = TwoLayerPerceptron(
        n_in,
        n_h,
        n_out,
        ALPHA,
        seed=2,
        input_offset=rng.normal(size=n_in),
        input_scale=rng.uniform(0.5, 2.0, n_in),
    )
    for name in ("W1", "b1", "W2", "b2"):
        setattr(net, name, rng.normal(size=getattr(net, name).shape))
    x = rng.normal(size=n_in)
    e = rng.normal(size=n_out)
    theta0 = weights(net)
    target = net.forward(x).copy() + e

    def loss(params):
        W1, b1, W2, b2 = params
        xs = (x - net.input_offset) * net.input_scale
        y = W2 @ logsig(W1 @ xs + b1) + b2
        return float(np.sum((target - y) ** 2))

    step = 1e-6
    grads = []
    for i, p in enumerate(theta0):
        g = np.zeros_like(p)
        for idx in np.ndindex(p.shape):
            plus = [q.copy() for q in theta0]
            minus = [q.copy() for q in theta0]
            plus[i][idx] += step
            minus[i][idx] -= step
            g[idx] = (loss(plus) - loss(minus)) / (2 * step)
        grads.append(g)
    net.forward(x)
    net.train(e)
    for name, before, after, g in zip(
        ("W1", "b1", "W2", "b2"), theta0, weights(net), grads, strict=True
    ):
        np.testing.assert_allclose(
            after - before, -ALPHA * g, rtol=0, atol=1e-8 * ALPHA, err_msg=name
        )
        assert np.abs(after - before).max() > 1e-4


# ---------------------------------------------------------------------------------------------
# the input spec, the checks at construction, state and description


@pytest.mark.parametrize(
    "spec, names",
    [
        ("q", ("q",)),
        (" q , dq ", ("q", "dq")),
        ("q,v", ("q", "dq")),
        ("ddq_des,q_des,dq_des,dq,q", ("ddq_des", "q_des", "dq_des", "dq", "q")),
    ],
)
def test_parse_inputs(spec, names):
    assert parse_inputs(spec) == names


@pytest.mark.parametrize("spec", ["", "  ", None, 3, "q,x", "q,q", "v,dq", "q,,dq"])
def test_parse_inputs_refuses(spec):
    with pytest.raises(ConfigError, match="NOTC inputs"):
        parse_inputs(spec)


def test_parse_inputs_names_the_culprit():
    with pytest.raises(ConfigError, match=re.escape("(got ['x'])")):
        parse_inputs("q,x")
    with pytest.raises(ConfigError, match=re.escape("(got ('q', 'dq', 'dq'))")):
        parse_inputs("q,v,dq")


def test_reset_clears_the_saturation_flags():
    notc = NOTC(StubBase(), randomised_network(2, seed=1))
    V = notc.step(0.0, np.zeros(2), np.zeros(2)).copy()
    notc.applied(V - 1.0)
    np.testing.assert_array_equal(notc.saturated, [True, True])
    notc.reset()
    np.testing.assert_array_equal(notc.saturated, [False, False])
    assert notc.saturated.dtype == bool  # a mask per joint


def test_input_size_counts_positions_nq_and_rates_nv():
    """A continuous joint: nq = 3 configuration entries, nv = 2 velocity entries."""
    assert input_size(("q",), 3, 2) == 3
    assert input_size(("dq",), 3, 2) == 2
    assert input_size(NOTC_SIGNALS, 3, 2) == 3 + 2 + 3 + 2 + 2


class StatefulBase(StubBase):
    """A base controller with an internal state of three numbers and a reference attribute."""

    def __init__(self, reference=None) -> None:
        super().__init__()
        self.state = np.array([1.0, 2.0, 3.0])
        if reference is not None:
            self.reference = reference

    def get_state(self):
        return self.state.copy()

    def set_state(self, state):
        self.state[:] = state


def test_get_and_set_state_carry_the_base_state_then_the_weights():
    """The state is the base's, then the network's flat vector: [W1 | b1] row by row, then
    [W2 | b2] (TwoLayerPerceptron.reset); set_state of another NOTC's state copies it all."""
    base = StatefulBase()
    net = randomised_network(2, seed=4)
    notc = NOTC(base, net)
    layers = [np.hstack([net.W1, net.b1[:, None]]), np.hstack([net.W2, net.b2[:, None]])]
    want = np.concatenate([[1.0, 2.0, 3.0], *(x.ravel() for x in layers)])
    np.testing.assert_array_equal(notc.get_state(), want)
    other_base, other_net = StatefulBase(), randomised_network(2, seed=6)
    other_base.state[:] = (-4.0, 5.0, -6.0)
    NOTC(base, net).set_state(NOTC(other_base, other_net).get_state())
    np.testing.assert_array_equal(base.state, (-4.0, 5.0, -6.0))
    np.testing.assert_array_equal(net.parameters(), other_net.parameters())


def test_reference_comes_from_the_base_when_not_given():
    r = ref()
    notc = NOTC(StatefulBase(reference=r), TwoLayerPerceptron(2, 3, 2, ALPHA), inputs="q_des")
    assert notc.reference is r
    with pytest.raises(ConfigError, match="reference"):
        NOTC(StubBase(), TwoLayerPerceptron(2, 3, 2, ALPHA), inputs="q_des")


def test_nq_sets_the_size_of_position_inputs():
    net = TwoLayerPerceptron(3 + 2, 3, 2, ALPHA)
    notc = NOTC(StubBase(), net, inputs="q,dq", nq=3)
    assert notc.nq == 3 and notc.nv == 2
    with pytest.raises(ConfigError, match="need 4 inputs"):
        NOTC(StubBase(), net, inputs="q,dq")


@pytest.mark.parametrize(
    "kwargs, culprit",
    [
        ({"teaching": "v_ct"}, "NOTC teaching signal 'v_ct' is not a signal of StubBase"),
        ({"network": (3, 3, 2)}, "NOTC network sizes (3, 3, 2) do not fit: need 2 inputs"),
        ({"network": (2, 3, 3)}, "NOTC network sizes (2, 3, 3) do not fit: need 2 inputs"),
        ({"leakage": -1e-3}, "NOTC.leakage (sigma) [-] must be >= 0"),
        ({"dead_zone": -1e-3}, "NOTC.dead_zone [V] must be >= 0"),
        ({"output_limit": 0.0}, "NOTC.output_limit [V] must be > 0"),
        ({"freeze_when_saturated": 1}, "NOTC.freeze_when_saturated must be true or false"),
        ({"clip_tolerance": -1e-12}, "NOTC.clip_tolerance [V] must be >= 0"),
    ],
)
def test_construction_refuses(kwargs, culprit):
    """Each refusal is one line that starts with the field's name (and unit)."""
    kwargs = dict(kwargs)
    sizes = kwargs.pop("network", (2, 3, 2))
    with pytest.raises(ConfigError, match="^" + re.escape(culprit)):
        NOTC(StubBase(), TwoLayerPerceptron(*sizes, ALPHA), **kwargs)


def test_limits_at_their_allowed_ends_are_accepted():
    notc = NOTC(StubBase(), TwoLayerPerceptron(2, 3, 2, ALPHA), leakage=0.0, dead_zone=0.0,
                output_limit=1e-9, clip_tolerance=0.0)  # fmt: skip
    assert (notc.leakage, notc.dead_zone, notc.output_limit, notc.clip_tolerance) == (
        0.0,
        0.0,
        1e-9,
        0.0,
    )


def test_reset_logs_the_norm_of_the_seeded_weights():
    """After reset the weight norm is that of W1, b1 drawn uniform in [-0.5, 0.5] from the seed
    (W1 first, W2 = b2 = 0), computed here from the generator itself."""
    notc = NOTC(StubBase(), TwoLayerPerceptron(2, 3, 2, ALPHA, seed=9))
    notc.signals["nn_weight_norm"][0] = -1.0
    notc.signals["v_nn"][:] = 5.0
    notc.reset()
    rng = np.random.default_rng(9)
    W1, b1 = rng.uniform(-0.5, 0.5, (3, 2)), rng.uniform(-0.5, 0.5, 3)
    want = math.sqrt(np.sum(W1**2) + np.sum(b1**2))
    assert notc.signals["nn_weight_norm"][0] == pytest.approx(want, rel=1e-14)
    np.testing.assert_array_equal(notc.signals["v_nn"], np.zeros(2))


def test_prepare_reaches_the_base():
    class Recording(StubBase):
        def prepare(self, times):
            self.prepared = np.array(times)

    base = Recording()
    NOTC(base, TwoLayerPerceptron(2, 3, 2, ALPHA)).prepare([0.0, 1e-3])
    np.testing.assert_array_equal(base.prepared, [0.0, 1e-3])


def test_describe_names_every_option_with_its_value():
    net = TwoLayerPerceptron(4, 3, 2, 0.03, seed=5, init_range=0.25, input_offset=(1, 2, 3, 4),
                             input_scale=(0.5, 0.5, 2, 2))  # fmt: skip
    base = StubBase()
    notc = NOTC(base, net, teaching="other", inputs="q,v", leakage=0.1, dead_zone=0.2,
                output_limit=3.0, freeze_when_saturated=False)  # fmt: skip
    assert notc.describe() == {
        "type": "NOTC",
        "base": {"type": "StubBase"},
        "teaching": "other",
        "inputs": "q,v",
        "sizes": [4, 3, 2],
        "learning_rate": 0.03,
        "seed": 5,
        "init_range": 0.25,
        "input_offset": [1.0, 2.0, 3.0, 4.0],
        "input_scale": [0.5, 0.5, 2.0, 2.0],
        "leakage": 0.1,
        "dead_zone_V": 0.2,
        "output_limit_V": 3.0,
        "freeze_when_saturated": False,
    }


def test_aliases_wrap_the_paper_law():
    assert resolve("notc") == ("ct", {})
    assert resolve("notc-qv") == ("ct", {"inputs": "q,dq"})
    assert resolve("notc-noct") == ("pd-ffc", {})


# ---------------------------------------------------------------------------------------------
# batches: the runs alone are the reference (the same arithmetic row by row, so equal to the bit)


def _paper_notc(seed, lr, inputs="q", **options):
    from notc_pin.control import IndependentJointCT
    from notc_pin.models import PAPER_URDF, load_robot, paper_motors, paper_reference

    reference = paper_reference()
    base = IndependentJointCT(
        load_robot(PAPER_URDF, with_visuals=False).model,
        paper_motors(False),
        (7.45, 9.40),
        (5.0, 0.20),
        reference,
    )
    n_in = input_size(parse_inputs(inputs), 2, 2)
    net = TwoLayerPerceptron(n_in, 3, 2, lr, seed=seed, init_range=0.5)
    return NOTC(base, net, inputs=inputs, **options)


@pytest.mark.parametrize(("inputs", "options"), [("q", {}), ("q,dq_des,dq", {"leakage": 0.1})])
def test_stacked_notc_steps_and_freezes_each_run_as_alone(inputs, options):
    """Three runs (own seeds, learning rates): every row of the output, signals and weights
    equals that run alone, including under the drive: run 0 with both joints clipped keeps its
    weights (with leakage too), run 1 with one joint clipped learns from the other, run 2
    unclipped learns fully."""
    setups = ((0, 0.045), (5, 0.02), (9, 0.1))
    alone = [_paper_notc(s, lr, inputs, **options) for s, lr in setups]
    batch = NOTC.stack([_paper_notc(s, lr, inputs, **options) for s, lr in setups])
    assert NOTC.stack([_paper_notc(0, 0.045, inputs, **options)]).batch == 1  # a batch of one
    assert batch.batch == 3 and batch.base.batch == 3 and batch.network.batch == 3
    grid = np.arange(0, 50) * 1e-3
    for c in (*alone, batch):
        c.prepare(grid)
        c.reset()
    assert batch.signals["nn_weight_norm"].shape == (3, 1)
    assert batch.signals["v_nn"].shape == (3, 2) and batch.saturated.shape == (3, 2)
    rng = np.random.default_rng(11)
    clip = np.array([[True, True], [False, True], [False, False]])
    for k in range(6):
        t = grid[10 * k % 50]
        q, v = rng.uniform(-0.3, 0.3, (3, 2)), rng.uniform(-1, 1, (3, 2))
        before = batch.network.parameters().copy()
        V = np.array(batch.step(t, q, v))
        applied = np.where(clip, V - 0.5, V) if k % 2 else V  # every other period clipped
        batch.applied(applied)
        for i, c in enumerate(alone):
            np.testing.assert_array_equal(V[i], c.step(t, q[i], v[i]))
            c.applied(applied[i])
            np.testing.assert_array_equal(batch.network.parameters()[i], c.network.parameters())
            for name in ("v_nn", "v_pd", "nn_weight_norm"):
                np.testing.assert_array_equal(batch.signals[name][i], c.signals[name])
            np.testing.assert_array_equal(batch.saturated[i], c.saturated)
        after = batch.network.parameters()
        assert np.array_equal(after[0], before[0]) == bool(k % 2)  # frozen when fully clipped
        assert not np.array_equal(after[1], before[1]) and not np.array_equal(after[2], before[2])
    assert not np.array_equal(batch.signals["v_nn"][0], batch.signals["v_nn"][2])


@pytest.mark.parametrize(
    ("option", "what"),
    [
        ({"teaching": "em"}, "NOTC.teaching"),
        ({"inputs": "q,dq"}, "NOTC.input_names"),
        ({"leakage": 0.1}, "NOTC.leakage"),
        ({"dead_zone": 0.01}, "NOTC.dead_zone"),
        ({"output_limit": 5.0}, "NOTC.output_limit"),
        ({"freeze_when_saturated": False}, "NOTC.freeze_when_saturated"),
        ({"clip_tolerance": 1e-6}, "NOTC.clip_tolerance"),
    ],
)
def test_stack_refuses_notcs_that_differ_in_an_option(option, what):
    a = _paper_notc(0, 0.045)
    kw = dict(option)
    inputs = kw.pop("inputs", "q")
    b = _paper_notc(1, 0.045, inputs, **kw)
    with pytest.raises(ConfigError, match=rf"^runs of a batch must share {what}; run 1"):
        NOTC.stack([a, b])
    with pytest.raises(ConfigError, match="share the controller type"):
        NOTC.stack([a, a.base])
