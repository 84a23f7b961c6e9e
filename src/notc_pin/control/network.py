"""Two-layer perceptron trained online by steepest-descent back-propagation (paper eqs. 1-4).

Layer 1: a1 = logsig(W1 x + b1) (log-sigmoid); layer 2: y = W2 a1 + b2 (linear).
Given the error e(k) (the teaching signal; the paper uses the PD outputs, volts), the
sensitivities and updates are
    S2 = -2 F2'(n2) e = -2 e                            (3), linear output: F2' = I
    S1 = F1'(n1) W2^T S2,  F1' = diag(a1 (1 - a1))       (4)
    W^m <- W^m - alpha S^m (a^{m-1})^T                   (1)
    b^m <- b^m - alpha S^m                               (2)
which is gradient descent on |t - y|^2 with t = y + e (Hagan, Demuth & Beale).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
from scipy.special import expit

from notc_pin.errors import ConfigError, check_positive, check_vector


class TwoLayerPerceptron:
    """Log-sigmoid hidden layer, linear output layer, any sizes.

    Args:
        n_in, n_hidden, n_out: layer sizes.
        learning_rate: alpha of eqs. (1)-(2) [-] (> 0).
        seed: seed of the generator drawing the initial W1, b1 (uniform in +-init_range);
            W2 and b2 start at zero, so the initial output is zero.
        init_range: half-width of the initial uniform draw of W1, b1.
        input_offset, input_scale: the network sees (x - input_offset) * input_scale.
    """

    def __init__(
        self,
        n_in: int,
        n_hidden: int,
        n_out: int,
        learning_rate: float,
        seed: int = 0,
        init_range: float = 0.5,
        input_offset: Sequence[float] | None = None,
        input_scale: Sequence[float] | None = None,
    ) -> None:
        for name, val in (("n_in", n_in), ("n_hidden", n_hidden), ("n_out", n_out)):
            if not isinstance(val, int | np.integer) or val < 1:
                raise ConfigError(f"TwoLayerPerceptron.{name} must be an integer >= 1, got {val!r}")
        self.sizes = (int(n_in), int(n_hidden), int(n_out))
        self.learning_rate = check_positive("TwoLayerPerceptron.learning_rate", learning_rate)
        self.init_range = check_positive("TwoLayerPerceptron.init_range", init_range)
        if not isinstance(seed, int | np.integer):
            raise ConfigError(f"TwoLayerPerceptron.seed must be an integer, got {seed!r}")
        self.seed = int(seed)
        off = np.zeros(n_in) if input_offset is None else input_offset
        scl = np.ones(n_in) if input_scale is None else input_scale
        self.input_offset = np.array(check_vector("input_offset", off, n_in))
        self.input_scale = np.array(check_vector("input_scale", scl, n_in))
        self._plain_input = bool(np.all(self.input_offset == 0) and np.all(self.input_scale == 1))
        self.reset()

    batch: int | None = None
    """Networks trained side by side: None for one (arrays as documented), else B: every array
    gains a first axis of B (see :meth:`stack`), ``learning_rate`` is (B, 1), ``seed`` a tuple."""

    def reset(self) -> None:
        """Redraw the initial weights from the seed; clear the cached activations.

        All weights and biases live in one flat vector (W1 | b1 row by row, then W2 | b2), so a
        layer is one matrix [W b] applied to the input with a 1 appended, and the weight norm is
        one dot product; ``W1``, ``b1``, ``W2``, ``b2`` are views into it.
        """
        n_in, n_h, n_out = self.sizes
        bs = () if self.batch is None else (self.batch,)
        r = self.init_range
        n1 = n_h * (n_in + 1)
        self._theta = np.zeros((*bs, n1 + n_out * (n_h + 1)))
        self._L1 = self._theta[..., :n1].reshape(*bs, n_h, n_in + 1)  # [W1 | b1]
        self._L2 = self._theta[..., n1:].reshape(*bs, n_out, n_h + 1)  # [W2 | b2]
        self._W1, self._b1 = self._L1[..., :n_in], self._L1[..., n_in]
        self._W2, self._b2 = self._L2[..., :n_h], self._L2[..., n_h]
        seeds = (self.seed,) if self.batch is None else self.seed
        W1 = self._W1.reshape(-1, n_h, n_in)
        b1 = self._b1.reshape(-1, n_h)
        for k, seed in enumerate(seeds):  # one generator per network: W1, then b1
            rng = np.random.default_rng(seed)
            W1[k] = rng.uniform(-r, r, size=(n_h, n_in))
            b1[k] = rng.uniform(-r, r, size=n_h)
        # the factors of the update's outer products in one buffer: [S1 | S2 | xa | a1a], xa the
        # (normalised) input then 1, a1a the hidden activations then 1 (see train)
        o_x, o_a = n_h + n_out, n_h + n_out + n_in + 1
        self._factors = np.ones((*bs, o_a + n_h + 1))
        self._S1, self._S2 = self._factors[..., :n_h], self._factors[..., n_h:o_x]
        self._xa = self._factors[..., o_x:o_a]  # (x - offset) * scale, then 1
        self._x = self._xa[..., :n_in]
        self._a1a = self._factors[..., o_a:]  # hidden activations, then 1
        self._a1 = self._a1a[..., :n_h]
        self._S1[...] = 0.0
        self._S2[...] = 0.0
        self._n1 = np.zeros((*bs, n_h))
        self._y = np.zeros((*bs, n_out))
        self._g = np.zeros((*bs, n_h))
        self._ones = np.ones(n_h)
        # theta's entry (L1 (h, c) then L2 (o, c)) is updated by S[h] a_prev[c]: the indices in
        # the factor buffer of both factors of every entry, and the gathered pair [S.. | a..]
        rows1, cols1 = np.divmod(np.arange(n1), n_in + 1)
        rows2, cols2 = np.divmod(np.arange(n_out * (n_h + 1)), n_h + 1)
        left = np.concatenate([rows1, n_h + rows2])
        right = np.concatenate([o_x + cols1, o_a + cols2])
        self._pick = np.concatenate([left, right])
        n_theta = self._theta.shape[-1]
        self._picked = np.zeros((*bs, 2 * n_theta))
        self._step = np.zeros((*bs, n_theta))  # the update, theta -= step
        self._G1 = self._step[..., :n1].reshape(*bs, n_h, n_in + 1)
        self._G2 = self._step[..., n1:].reshape(*bs, n_out, n_h + 1)
        # (an array, also for one network: NumPy takes it faster than a Python float)
        self._minus_2_alpha = np.asarray(-2.0 * self.learning_rate, dtype=float)
        self._S1col, self._S2col = self._S1[..., None], self._S2[..., None]
        self._xrow, self._a1row = self._xa[..., None, :], self._a1a[..., None, :]
        self._W2T = np.swapaxes(self.W2, -1, -2)
        # matrix-vector products as (..., m, k) @ (..., k, 1), written into column views
        self._xcol, self._n1col = self._xa[..., None], self._n1[..., None]
        self._a1col, self._ycol = self._a1a[..., None], self._y[..., None]
        self._S2vec, self._gcol = self._S2[..., None], self._g[..., None]

    @classmethod
    def stack(cls, networks: Sequence[TwoLayerPerceptron]) -> TwoLayerPerceptron:
        """B networks of the same sizes, initial range and input normalisation, trained side by
        side (their own seeds and learning rates): every array gains a first axis of B."""
        from notc_pin.control.base import require_same, stacked

        require_same(networks, "the network sizes", lambda n: n.sizes)
        require_same(networks, "the network init_range", lambda n: n.init_range)
        require_same(networks, "the network input_offset", lambda n: n.input_offset)
        require_same(networks, "the network input_scale", lambda n: n.input_scale)
        first = networks[0]
        if first.batch is not None:
            raise ConfigError("TwoLayerPerceptron.stack takes single networks")
        net = copy.copy(first)
        net.batch = len(networks)
        net.seed = tuple(n.seed for n in networks)
        net.learning_rate = stacked([n.learning_rate for n in networks])
        net.reset()
        return net

    # The layers are views into one flat vector; assigning a layer writes into it.
    def _set_layer(self, name: str, value) -> None:
        """Write ``value`` into the layer view ``name`` in place (same shape required)."""
        view = getattr(self, name)
        value = np.asarray(value, dtype=float)
        if value.shape != view.shape:
            raise ConfigError(f"{name[1:]} must have shape {view.shape}, got {value.shape}")
        view[...] = value

    W1 = property(
        lambda self: self._W1,
        lambda self, v: self._set_layer("_W1", v),
        doc="hidden weights (n_hidden, n_in)",
    )
    b1 = property(
        lambda self: self._b1,
        lambda self, v: self._set_layer("_b1", v),
        doc="hidden biases (n_hidden,)",
    )
    W2 = property(
        lambda self: self._W2,
        lambda self, v: self._set_layer("_W2", v),
        doc="output weights (n_out, n_hidden)",
    )
    b2 = property(
        lambda self: self._b2,
        lambda self, v: self._set_layer("_b2", v),
        doc="output biases (n_out,)",
    )

    def forward(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Network output y for input x; caches the activations for :meth:`train`.

        The returned array is reused by the next call; with ``out`` (a C-contiguous array of
        y's shape) y is written there and ``out`` returned."""
        if self._plain_input:
            self._x[...] = x
        else:
            np.subtract(x, self.input_offset, self._x)
            self._x *= self.input_scale
        # one network: ``dot`` (the cheapest call); a batch: the same matrix-vector products,
        # one per network (``matmul`` over the first axis), so each row equals its network alone
        if self.batch is None:
            self._L1.dot(self._xa, self._n1)  # W1 x + b1
            expit(self._n1, self._a1)  # 1 / (1 + exp(-n1))
            return self._L2.dot(self._a1a, self._y if out is None else out)  # W2 a1 + b2
        np.matmul(self._L1, self._xcol, out=self._n1col)
        expit(self._n1, self._a1)
        np.matmul(self._L2, self._a1col, out=self._ycol if out is None else out[..., None])
        return self._y if out is None else out

    def sensitivities(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S1, S2) of eqs. (3)-(4) for error ``e`` at the last forward pass (reused buffers)."""
        S1, S2 = self._S1, self._S2
        np.multiply(e, -2.0, S2)
        np.matmul(self._W2T, self._S2vec, out=self._gcol)
        np.subtract(1.0, self._a1, S1)
        S1 *= self._a1
        S1 *= self._g  # a1 (1 - a1) W2^T S2
        return S1, S2

    def gradients(self, e: np.ndarray) -> tuple[np.ndarray, ...]:
        """(dW1, db1, dW2, db2): gradient of |t - y|^2, t = y + e, at the last forward pass."""
        S1, S2 = self.sensitivities(e)
        dW1 = S1[..., :, None] * self._x[..., None, :]
        dW2 = S2[..., :, None] * self._a1[..., None, :]
        return dW1, S1.copy(), dW2, S2.copy()

    def train(self, e: np.ndarray) -> None:
        """One update by eqs. (1)-(4) with teaching error ``e``, after :meth:`forward`.

        The learning rate is folded into the sensitivities (alpha S2 = -2 alpha e, alpha S1 =
        F1' W2^T alpha S2), so each layer's update [W | b] -= (alpha S) [a_prev | 1]^T is one outer
        product and one subtraction."""
        S1, S2, a1 = self._S1, self._S2, self._a1
        np.multiply(e, self._minus_2_alpha, S2)  # alpha S2
        np.matmul(self._W2T, self._S2vec, out=self._gcol)  # before W2 changes
        np.subtract(self._ones, a1, S1)
        S1 *= a1
        S1 *= self._g  # alpha S1
        # the outer products S1 xa^T and S2 a1a^T into one update vector, then one subtraction
        # (per entry the product S1[h] xa[c] or S2[o] a1a[c] and theta - it, as layer by layer)
        if self.batch is None:  # one network: its factors gathered side by side, one product
            picked, n = self._picked, self._step.shape[-1]
            self._factors.take(self._pick, out=picked)
            np.multiply(picked[:n], picked[n:], self._step)
        else:  # a batch: the products written into the update's layer views
            np.multiply(self._S1col, self._xrow, self._G1)
            np.multiply(self._S2col, self._a1row, self._G2)
        np.subtract(self._theta, self._step, self._theta)

    def weight_norm(self) -> float | np.ndarray:
        """Frobenius norm of all weights and biases [-] (one per network of a batch)."""
        theta = self._theta
        if theta.ndim == 1:
            return math.sqrt(theta.dot(theta))
        return np.sqrt(np.vecdot(theta, theta))  # per row the dot product above, to the bit

    def parameters(self) -> np.ndarray:
        """All weights and biases as one flat vector (W1, b1, W2, b2) (a row per network of a
        batch)."""
        bs = self._theta.shape[:-1]
        parts = (self.W1, self.b1, self.W2, self.b2)
        return np.concatenate([p.reshape(*bs, -1) for p in parts], axis=-1)
