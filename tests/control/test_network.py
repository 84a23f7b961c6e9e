"""TwoLayerPerceptron: eqs. (1)-(4) of the paper, checked against finite differences and by hand."""

from __future__ import annotations

import numpy as np
import pytest

from notc_pin.control import TwoLayerPerceptron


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
