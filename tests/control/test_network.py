"""TwoLayerPerceptron: eqs. (1)-(4) of the paper, checked against finite differences and by hand."""

from __future__ import annotations

import re

import numpy as np
import pytest

from notc_pin.control import TwoLayerPerceptron
from notc_pin.errors import ConfigError


def logsig(n):
    return 1.0 / (1.0 + np.exp(-n))


def manual_output(x, W1, b1, W2, b2):
    return W2 @ logsig(W1 @ x + b1) + b2


def _randomise(net: TwoLayerPerceptron, rng) -> None:
    """Non-zero W2, b2 so that every gradient term is exercised."""
    net.W1 = rng.normal(size=net.W1.shape)
    net.b1 = rng.normal(size=net.b1.shape)
    net.W2 = rng.normal(size=net.W2.shape)
    net.b2 = rng.normal(size=net.b2.shape)


@pytest.mark.parametrize("sizes", [(2, 3, 2), (1, 1, 1), (4, 7, 3), (3, 5, 1)])
def test_gradients_match_finite_differences(sizes):
    rng = np.random.default_rng(sum(sizes))
    net = TwoLayerPerceptron(*sizes, learning_rate=0.1, seed=3)
    _randomise(net, rng)
    x = rng.normal(size=sizes[0])
    e = rng.normal(size=sizes[2])
    y0 = net.forward(x).copy()
    t = y0 + e  # the target implied by teaching error e, held fixed
    grads = net.gradients(e)
    params = [net.W1, net.b1, net.W2, net.b2]

    def loss():
        y = manual_output(x, net.W1, net.b1, net.W2, net.b2)
        return float(np.sum((t - y) ** 2))

    eps = 1e-6
    for P, G in zip(params, grads, strict=True):
        assert G.shape == P.shape
        fd = np.zeros_like(P)
        for idx in np.ndindex(P.shape):
            old = P[idx]
            P[idx] = old + eps
            lp = loss()
            P[idx] = old - eps
            lm = loss()
            P[idx] = old
            fd[idx] = (lp - lm) / (2 * eps)
        np.testing.assert_allclose(G, fd, rtol=1e-6, atol=1e-8)


def test_gradients_use_input_scaling():
    rng = np.random.default_rng(5)
    net = TwoLayerPerceptron(
        2, 3, 2, 0.1, seed=1, input_offset=(0.5, -1.0), input_scale=(2.0, 0.25)
    )
    _randomise(net, rng)
    x = np.array([0.3, 0.8])
    xs = (x - np.array([0.5, -1.0])) * np.array([2.0, 0.25])
    y = net.forward(x)
    np.testing.assert_allclose(y, manual_output(xs, net.W1, net.b1, net.W2, net.b2), rtol=1e-13)
    e = np.array([0.2, -0.4])
    dW1 = net.gradients(e)[0]
    a1 = logsig(net.W1 @ xs + net.b1)
    S1 = a1 * (1 - a1) * (net.W2.T @ (-2 * e))
    np.testing.assert_allclose(dW1, np.outer(S1, xs), rtol=1e-13)


def test_train_is_one_explicit_update_of_eqs_1_to_4():
    rng = np.random.default_rng(8)
    alpha = 0.045
    net = TwoLayerPerceptron(2, 3, 2, alpha, seed=0)
    _randomise(net, rng)
    W1, b1, W2, b2 = (p.copy() for p in (net.W1, net.b1, net.W2, net.b2))
    x = np.array([-0.2, 0.7])
    e = np.array([0.35, -0.15])
    y = net.forward(x)
    np.testing.assert_allclose(y, manual_output(x, W1, b1, W2, b2), rtol=1e-13)
    net.train(e)
    # eqs. (3), (4): sensitivities; (1), (2): updates
    n1 = W1 @ x + b1
    a1 = logsig(n1)
    S2 = -2.0 * e
    S1 = (a1 * (1 - a1)) * (W2.T @ S2)
    np.testing.assert_allclose(net.W2, W2 - alpha * np.outer(S2, a1), rtol=1e-13)
    np.testing.assert_allclose(net.b2, b2 - alpha * S2, rtol=1e-13)
    np.testing.assert_allclose(net.W1, W1 - alpha * np.outer(S1, x), rtol=1e-13)
    np.testing.assert_allclose(net.b1, b1 - alpha * S1, rtol=1e-13)


def test_train_step_reduces_the_loss_for_small_alpha():
    rng = np.random.default_rng(9)
    net = TwoLayerPerceptron(2, 4, 2, 1e-3, seed=2)
    _randomise(net, rng)
    x = rng.normal(size=2)
    e = rng.normal(size=2)
    t = net.forward(x) + e
    net.train(e)
    y1 = net.forward(x)
    assert np.sum((t - y1) ** 2) < np.sum(e**2)


def test_initial_output_is_zero_and_initial_weights_in_range():
    net = TwoLayerPerceptron(2, 3, 2, 0.045, seed=7, init_range=0.5)
    rng = np.random.default_rng(0)
    for _ in range(5):
        np.testing.assert_array_equal(net.forward(rng.normal(size=2) * 3), np.zeros(2))
    assert np.all(np.abs(net.W1) <= 0.5) and np.all(np.abs(net.b1) <= 0.5)
    assert np.any(net.W1 != 0)
    np.testing.assert_array_equal(net.W2, 0.0)
    np.testing.assert_array_equal(net.b2, 0.0)
    assert net.W1.shape == (3, 2) and net.W2.shape == (2, 3)


def test_reset_reproduces_seeded_weights():
    net = TwoLayerPerceptron(2, 3, 2, 0.045, seed=42)
    W1, b1 = net.W1.copy(), net.b1.copy()
    x = np.array([0.1, 0.2])
    for _ in range(20):
        net.forward(x)
        net.train(np.array([1.0, -1.0]))
    assert not np.allclose(net.W1, W1)
    assert not np.allclose(net.W2, 0.0)
    net.reset()
    np.testing.assert_array_equal(net.W1, W1)
    np.testing.assert_array_equal(net.b1, b1)
    np.testing.assert_array_equal(net.W2, 0.0)
    np.testing.assert_array_equal(net.b2, 0.0)
    # a second network with the same seed draws the same weights
    other = TwoLayerPerceptron(2, 3, 2, 0.1, seed=42)
    np.testing.assert_array_equal(other.W1, W1)
    np.testing.assert_array_equal(other.b1, b1)


def test_different_seeds_differ():
    a = TwoLayerPerceptron(2, 3, 2, 0.045, seed=0)
    b = TwoLayerPerceptron(2, 3, 2, 0.045, seed=1)
    assert not np.allclose(a.W1, b.W1)
    assert not np.allclose(a.b1, b.b1)


def test_hidden_layer_is_logsig_output_is_linear():
    rng = np.random.default_rng(4)
    net = TwoLayerPerceptron(1, 1, 1, 0.1, seed=0)
    net.W1[:] = 1.0
    net.b1[:] = 0.0
    net.W2[:] = 2.0
    net.b2[:] = -1.0
    for x in (-3.0, 0.0, 1.5):
        y = net.forward(np.array([x]))[0]
        assert y == pytest.approx(2.0 / (1.0 + np.exp(-x)) - 1.0, rel=1e-13, abs=1e-15)
    # linear output layer: y is affine in W2 and b2 at fixed input
    net = TwoLayerPerceptron(3, 4, 2, 0.1, seed=1)
    _randomise(net, rng)
    x = rng.normal(size=3)
    y1 = net.forward(x).copy()
    net.W2 *= 3.0
    net.b2 *= 3.0
    np.testing.assert_allclose(net.forward(x), 3.0 * y1, rtol=1e-12)
    # hidden layer saturates between 0 and 1: output bounded by |W2| sums + |b2|
    net.W1 *= 100.0
    y_big = net.forward(x)
    bound = np.abs(net.W2).sum(axis=1) + np.abs(net.b2)
    assert np.all(np.abs(y_big) <= bound + 1e-12)


def test_training_on_constant_target_converges():
    net = TwoLayerPerceptron(2, 3, 2, 0.05, seed=0)
    x = np.array([0.3, -0.4])
    target = np.array([1.5, -0.8])
    errors = []
    for _ in range(300):
        y = net.forward(x)
        e = target - y
        errors.append(float(np.linalg.norm(e)))
        net.train(e)
    assert errors[0] == pytest.approx(np.linalg.norm(target))
    assert errors[-1] < 1e-3 * errors[0]
    assert all(b <= a + 1e-12 for a, b in zip(errors[50:], errors[51:], strict=False))


def test_weight_norm_and_parameters():
    rng = np.random.default_rng(6)
    net = TwoLayerPerceptron(2, 3, 2, 0.1, seed=0)
    _randomise(net, rng)
    p = net.parameters()
    assert p.size == 3 * 2 + 3 + 2 * 3 + 2
    assert net.weight_norm() == pytest.approx(np.linalg.norm(p), rel=1e-13)
    np.testing.assert_array_equal(p[:6], net.W1.ravel())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_in": 0}, "^TwoLayerPerceptron.n_in must be an integer >= 1, got 0"),
        ({"n_hidden": 2.0}, "^TwoLayerPerceptron.n_hidden must be an integer >= 1, got 2.0"),
        ({"n_out": "2"}, "^TwoLayerPerceptron.n_out must be an integer >= 1, got '2'"),
        ({"learning_rate": 0.0}, "^TwoLayerPerceptron.learning_rate "),
        ({"init_range": -1.0}, "^TwoLayerPerceptron.init_range "),
        ({"seed": 1.5}, "^TwoLayerPerceptron.seed must be an integer, got 1.5"),
        ({"input_offset": (0.0,)}, "^input_offset must have 2 entries"),
        ({"input_scale": (1.0, 1.0, 1.0)}, "^input_scale must have 2 entries"),
    ],
)
def test_constructor_refuses_bad_input_naming_the_field(kwargs, match):
    args = {"n_in": 2, "n_hidden": 3, "n_out": 1, "learning_rate": 0.1} | kwargs
    with pytest.raises(ConfigError, match=match):
        TwoLayerPerceptron(**args)


def test_numpy_integers_are_accepted_sizes_and_seeds():
    net = TwoLayerPerceptron(np.int64(2), np.int32(3), np.int64(1), 0.1, seed=np.int64(4))
    assert net.sizes == (2, 3, 1) and all(type(s) is int for s in net.sizes)
    assert net.seed == 4 and type(net.seed) is int
    TwoLayerPerceptron(1, 1, 1, 0.1)  # sizes of one are allowed


def test_initial_draw_scales_with_init_range_and_fills_it():
    # W1, b1 ~ U(-r, r): the same seed with twice the range draws exactly twice the weights
    # (-r + 2 r u is linear in r; doubling is exact in binary)
    small = TwoLayerPerceptron(4, 200, 1, 0.1, seed=3, init_range=0.1)
    large = TwoLayerPerceptron(4, 200, 1, 0.1, seed=3, init_range=0.2)
    np.testing.assert_array_equal(large.W1, 2 * small.W1)
    np.testing.assert_array_equal(large.b1, 2 * small.b1)
    # 800 draws of U(-0.1, 0.1): all inside; the largest beyond 0.099 fails with probability
    # 0.99^800 < 4e-4 for any seed, and this seed is fixed
    assert np.all(np.abs(small.W1) <= 0.1) and np.abs(small.W1).max() > 0.099
    assert np.all(np.abs(small.b1) <= 0.1) and np.abs(small.b1).max() > 0.09
    assert np.any(small.W1 < 0) and np.any(small.W1 > 0)
    # the default range is +-0.5: five times the weights, to the rounding of -r + 2 r u
    # (two roundings of numbers up to 0.5: 2 x eps/2 x 0.5 each, 4 eps x 0.5 in all)
    default = TwoLayerPerceptron(4, 200, 1, 0.1, seed=3)
    np.testing.assert_allclose(default.W1, 5 * small.W1, rtol=0, atol=4 * np.finfo(float).eps * 0.5)


def test_seed_defaults_to_zero():
    np.testing.assert_array_equal(
        TwoLayerPerceptron(2, 3, 1, 0.1).W1, TwoLayerPerceptron(2, 3, 1, 0.1, seed=0).W1
    )


def test_layer_assignment_checks_the_shape_and_writes_through():
    net = TwoLayerPerceptron(2, 3, 2, 0.1, seed=0)
    for name, shape in (("W1", (3, 2)), ("b1", (3,)), ("W2", (2, 3)), ("b2", (2,))):
        with pytest.raises(ConfigError, match="^" + re.escape(f"{name} must have shape {shape}")):
            setattr(net, name, np.zeros((7,)))
        setattr(net, name, np.full(shape, 0.25))
        np.testing.assert_array_equal(getattr(net, name), 0.25)
    # every parameter lives in the flat vector: the norm sees all 6 + 3 + 6 + 2 entries
    assert net.weight_norm() == pytest.approx(0.25 * np.sqrt(17), rel=1e-15)
    np.testing.assert_array_equal(net.parameters(), np.full(17, 0.25))


def test_sensitivities_by_hand_and_gradients_are_copies():
    rng = np.random.default_rng(11)
    net = TwoLayerPerceptron(2, 3, 2, 0.1, seed=0)
    _randomise(net, rng)
    x, e = np.array([0.4, -0.9]), np.array([0.3, -0.7])
    net.forward(x)
    a1 = logsig(net.W1 @ x + net.b1)
    S1, S2 = net.sensitivities(e)
    np.testing.assert_allclose(S2, -2 * e, rtol=1e-15)
    np.testing.assert_allclose(S1, a1 * (1 - a1) * (net.W2.T @ (-2 * e)), rtol=1e-13)
    dW1, db1, dW2, db2 = net.gradients(e)
    np.testing.assert_allclose(dW2, np.outer(-2 * e, a1), rtol=1e-13)
    np.testing.assert_allclose(db2, -2 * e, rtol=1e-15)
    np.testing.assert_allclose(db1, a1 * (1 - a1) * (net.W2.T @ (-2 * e)), rtol=1e-13)
    net.sensitivities(10 * e)  # the buffers change; the returned gradients do not
    np.testing.assert_allclose(db2, -2 * e, rtol=1e-15)
    np.testing.assert_allclose(db1, dW1[:, 0] / x[0], rtol=1e-13)


def test_train_with_input_scaling_updates_with_the_scaled_input():
    rng = np.random.default_rng(12)
    alpha = 0.05
    off, scl = np.array([0.5, -1.0]), np.array([2.0, 0.25])
    net = TwoLayerPerceptron(2, 3, 1, alpha, seed=1, input_offset=off, input_scale=scl)
    _randomise(net, rng)
    W1, b1, W2 = net.W1.copy(), net.b1.copy(), net.W2.copy()
    x, e = np.array([0.3, 0.8]), np.array([0.6])
    xs = (x - off) * scl
    net.forward(x)
    net.train(e)
    a1 = logsig(W1 @ xs + b1)
    S1 = a1 * (1 - a1) * (W2.T @ (-2 * e))
    np.testing.assert_allclose(net.W1, W1 - alpha * np.outer(S1, xs), rtol=1e-13)
    np.testing.assert_allclose(net.b1, b1 - alpha * S1, rtol=1e-13)
    # an offset alone or a scale alone also transforms the input
    for kw, xt in (({"input_offset": off}, x - off), ({"input_scale": scl}, x * scl)):
        n2 = TwoLayerPerceptron(2, 3, 1, alpha, seed=1, **kw)
        _randomise(n2, np.random.default_rng(12))
        y = n2.forward(x)[0]
        assert y == pytest.approx(manual_output(xt, n2.W1, n2.b1, n2.W2, n2.b2)[0], rel=1e-13)


def test_learning_rate_scales_the_update():
    # the update is alpha times the gradient: two nets differing in alpha move by the ratio
    rng = np.random.default_rng(13)
    nets = [TwoLayerPerceptron(2, 3, 2, a, seed=0) for a in (0.01, 0.03)]
    for net in nets:
        _randomise(net, np.random.default_rng(13))
    x, e = rng.normal(size=2), rng.normal(size=2)
    start = nets[0].parameters()
    steps = []
    for net in nets:
        net.forward(x)
        net.train(e)
        steps.append(net.parameters() - start)
    np.testing.assert_allclose(steps[1], 3 * steps[0], rtol=1e-9, atol=1e-15)


def test_uniform_offset_or_scale_is_still_applied():
    # an offset of all ones (scale 1) or a scale of all twos (offset 0) is not the identity
    x = np.array([0.3, -0.6])
    for kw, xt in (({"input_offset": (1.0, 1.0)}, x - 1.0), ({"input_scale": (2.0, 2.0)}, 2 * x)):
        net = TwoLayerPerceptron(2, 3, 1, 0.1, seed=1, **kw)
        _randomise(net, np.random.default_rng(14))
        y = net.forward(x)[0]
        assert y == pytest.approx(manual_output(xt, net.W1, net.b1, net.W2, net.b2)[0], rel=1e-13)


def test_forward_reuses_its_output_array():
    # documented: the returned array is overwritten by the next call
    net = TwoLayerPerceptron(2, 3, 2, 0.1, seed=0)
    _randomise(net, np.random.default_rng(15))
    y1 = net.forward(np.array([0.1, 0.2]))
    y2 = net.forward(np.array([-0.5, 0.9]))
    assert y1 is y2
    expect = manual_output(np.array([-0.5, 0.9]), net.W1, net.b1, net.W2, net.b2)
    np.testing.assert_allclose(y1, expect, rtol=1e-13)


def test_stacked_networks_train_side_by_side_each_as_alone():
    """stack: B networks with their own seeds and learning rates; every row of the batch's
    forward pass, update, weight norm and parameters equals that network alone, to the bit."""
    alone = [
        TwoLayerPerceptron(3, 5, 2, lr, seed=s, init_range=0.4, input_scale=[1.0, 2.0, 0.5])
        for s, lr in ((0, 0.045), (7, 0.01), (3, 0.2))
    ]
    batch = TwoLayerPerceptron.stack(
        [
            TwoLayerPerceptron(3, 5, 2, n.learning_rate, seed=n.seed, init_range=0.4,
                               input_scale=[1.0, 2.0, 0.5])
            for n in alone
        ]
    )  # fmt: skip
    assert batch.batch == 3 and batch.seed == (0, 7, 3)
    assert batch.learning_rate.shape == (3, 1)
    rng = np.random.default_rng(4)
    for _ in range(5):
        x, e = rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, (3, 2))
        y = batch.forward(x).copy()
        batch.train(e)
        for k, n in enumerate(alone):
            np.testing.assert_array_equal(y[k], n.forward(x[k]))
            n.train(e[k])
            np.testing.assert_array_equal(batch.parameters()[k], n.parameters())
            assert batch.weight_norm()[k] == n.weight_norm()
    assert batch.parameters().shape == (3, alone[0].parameters().size)
    batch.reset()  # each network back to its own seed's draw
    for k, n in enumerate(alone):
        n.reset()
        np.testing.assert_array_equal(batch.parameters()[k], n.parameters())


@pytest.mark.parametrize(
    ("other", "what"),
    [
        ({"n_hidden": 4}, "the network sizes"),
        ({"init_range": 0.3}, "the network init_range"),
        ({"input_offset": [0.1, 0.0]}, "the network input_offset"),
        ({"input_scale": [2.0, 1.0]}, "the network input_scale"),
    ],
)
def test_stacking_refuses_networks_of_another_shape(other, what):
    base = {"n_in": 2, "n_hidden": 3, "n_out": 2, "learning_rate": 0.1}
    a = TwoLayerPerceptron(**base)
    b = TwoLayerPerceptron(**{**base, **other})
    with pytest.raises(ConfigError, match=f"share {what}"):
        TwoLayerPerceptron.stack([a, b])
    with pytest.raises(ConfigError, match=r"^TwoLayerPerceptron\.stack takes single networks$"):
        TwoLayerPerceptron.stack([TwoLayerPerceptron.stack([a, a]), a])
