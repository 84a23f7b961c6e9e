"""The paper's NOTC run (``notc-disturbed``) simulated a second time, without the library.

Everything below is written from the paper's equations and docs/reconstruction.md, in plain
Python floats: the true and nominal arms from the closed-form 2-link model (``closed_form``,
not Pinocchio), the reference from its definition, the PD + FFC + CT law, the 2-3-2 network and
its update (eqs. 1-4), the motors, the zero-order hold and a classical RK4 of its own. The
library's run of the same scenario must give the same metrics: the motor-position error in the
read-out windows, the disturbance elimination time, the disturbance torque on the motors (the
compensation torque (K_m / R)(V_ct + V_nn) minus the load on the motor) and the PD + FFC voltage.

Tolerance. Both sides evaluate the same arithmetic in a different order (RNEA/ABA against the
closed form, a linear-map RK4 against this one), so they differ by rounding only. Each logged
signal is compared at every control instant with atol = REL_ROUND x the size of the operands it
is computed from (SCALE below: e_m = n (q_d - q) cancels terms of size n |q|, V_pd terms of size
Kp n |q|, ...): REL_ROUND = 1e-11 ~ eps x 5e4, one rounding per RK4 sub-step accumulated
linearly with unit gain over the run's 5e4 sub-steps (the loop is stable, so errors do not grow
faster). Measured: the largest difference is ~1e-13 of SCALE or less for every signal. A window
mean or maximum moves by no more than its samples, so the metrics get the same atol. (The
elbow's dwell errors, ~5e-11 rad, are below that atol: for them the comparison only says that
both runs leave a round-off-sized error.) The
elimination times are sample times; they are compared exactly, which is sound because the test
checks that no deviation near the end of the transient lies within atol of the 5 % threshold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import NOMINAL, TRUE

pytestmark = pytest.mark.slow  # a 10 s run in plain Python: a few seconds

# Table I (docs/reconstruction.md): true (accurate) and model (inaccurate) motors, both joints.
R, L, K, JM, BM = 3.5, 2.4e-3, 0.047, 3.3e-6, 1.0e-4  # true: ohm, H, N m/A = V s/rad, kg m^2, ...
R_, L_, K_, JM_, BM_ = 4.0, 1.3e-3, 0.053, 4.2e-6, 1.0e-3  # the controller's estimates
N = (88.0, 210.0)  # gear reductions, theta_m = n q
KP, KD = (7.45, 9.40), (5.0, 0.20)  # [V/rad], [V s/rad] on motor position / speed
TS, H, T_END = 1e-3, 2e-4, 10.0  # control period, RK4 step, duration [s]
ALPHA, SEED, HIDDEN = 0.045, 0, 3
STEP_T, STEP_TAU = 5.0, -2.0  # the load: -2 N m on each joint from 5 s
MOVES = (1.5, 6.5)  # move starts [s]; each 1.5 s long, 0.05 s blends, -0.048 rad/s
MOVE_T, BLEND, VC = 1.5, 0.05, -0.048

REL_ROUND = 1e-11
THETA_MAX = max(N) * 0.14  # largest |n q| of the run [rad] (both moves: 2 x 0.0696 rad)
SCALE = {  # size of the operands of each logged signal, in its unit
    "q": 0.14,  # rad
    "em": THETA_MAX,  # rad, motor side
    "v_pd_ffc": max(KP) * THETA_MAX,  # V
    "dist_motor": 0.1,  # N m: |tau_load| / n and (K/R) |V_ct + V_nn| stay below 0.06 N m
    "nn_weight_norm": 5.0,  # the norm stays below 4.4
}


def reference(t: float):
    """q_d, q_d', q_d'', q_d''' of one joint at t [s] (both joints have the same reference).

    From q = 0: per move a blend-in over [t0, t0 + tb] with q' = vc (3x^2 - 2x^3), x = (t - t0)
    / tb, a cruise at vc, and the mirrored blend-out; the jerk jumps at a blend's ends, where the
    value of the segment outside the open blend interval (zero) is taken."""
    q = v = a = j = 0.0
    for t0 in MOVES:
        s = t - t0
        if s <= 0.0:
            continue
        if s >= MOVE_T:
            q += VC * (MOVE_T - BLEND)
        elif s < BLEND:
            x = s / BLEND
            q += VC * BLEND * (x**3 - 0.5 * x**4)
            v += VC * (3 * x**2 - 2 * x**3)
            a += VC * (6 * x - 6 * x**2) / BLEND
            j += VC * (6 - 12 * x) / BLEND**2
        elif s <= MOVE_T - BLEND:
            q += VC * (0.5 * BLEND + (s - BLEND))
            v += VC
        else:  # blend-out: w = (T - s) / tb runs from 1 to 0, q' = vc (3w^2 - 2w^3)
            w = (MOVE_T - s) / BLEND
            q += VC * (MOVE_T - BLEND - BLEND * (w**3 - 0.5 * w**4))
            v += VC * (3 * w**2 - 2 * w**3)
            a -= VC * (6 * w - 6 * w**2) / BLEND
            j += VC * (6 - 12 * w) / BLEND**2
    return q, v, a, j


def arm_terms(arm, q1, q2, v1, v2):
    """M(q) entries and h(q, v) + g(q) [N m] of a 2-link arm of uniform rods (closed form)."""
    c2, s2 = math.cos(q2), math.sin(q2)
    m2, a1, lc1, lc2 = arm.m2, arm.a1, arm.lc1, arm.lc2
    m11 = arm.I1 + arm.m1 * lc1**2 + arm.I2 + m2 * (a1**2 + lc2**2 + 2 * a1 * lc2 * c2)
    m12 = arm.I2 + m2 * (lc2**2 + a1 * lc2 * c2)
    m22 = arm.I2 + m2 * lc2**2
    k = m2 * a1 * lc2 * s2
    g2 = m2 * lc2 * arm.g * math.cos(q1 + q2)
    g1 = (arm.m1 * lc1 + m2 * a1) * arm.g * math.cos(q1) + g2
    return m11, m12, m22, -k * (2 * v1 * v2 + v2**2) + g1, k * v1**2 + g2


def accel(q1, q2, v1, v2, i1, i2, te):
    """q'' of the true arm with rotors: (M + n^2 J_m) q'' + h + g = n K i - n^2 B_m q' + te."""
    m11, m12, m22, hg1, hg2 = arm_terms(TRUE, q1, q2, v1, v2)
    n1, n2 = N
    m11 += n1 * n1 * JM
    m22 += n2 * n2 * JM
    r1 = n1 * K * i1 - n1 * n1 * BM * v1 + te - hg1
    r2 = n2 * K * i2 - n2 * n2 * BM * v2 + te - hg2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def rk4(x, V1, V2, te, h):
    """One classical RK4 step of h [s] of x = (q1, q2, v1, v2, i1, i2) under held V [V] and te
    [N m]; L di/dt = V - R i - K n q' per motor."""
    n1, n2 = N

    def f(q1, q2, v1, v2, i1, i2):
        a1, a2 = accel(q1, q2, v1, v2, i1, i2, te)
        return v1, v2, a1, a2, (V1 - R * i1 - K * n1 * v1) / L, (V2 - R * i2 - K * n2 * v2) / L

    k1 = f(*x)
    k2 = f(*[a + 0.5 * h * b for a, b in zip(x, k1, strict=True)])
    k3 = f(*[a + 0.5 * h * b for a, b in zip(x, k2, strict=True)])
    k4 = f(*[a + h * b for a, b in zip(x, k3, strict=True)])
    return tuple(
        a + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
    )


def load(t: float) -> float:
    """External joint torque [N m]: the step, switched at the sub-step that starts at 5 s."""
    return STEP_TAU if t >= STEP_T - 1e-9 else 0.0


class Network:
    """2-3-2: a1 = logsig(W1 q + b1), y = W2 a1 + b2; W1 then b1 uniform in [-0.5, 0.5] from a
    generator seeded with SEED, W2 = b2 = 0 (docs/reconstruction.md)."""

    def __init__(self) -> None:
        rng = np.random.default_rng(SEED)
        self.W1 = rng.uniform(-0.5, 0.5, size=(HIDDEN, 2)).tolist()
        self.b1 = rng.uniform(-0.5, 0.5, size=HIDDEN).tolist()
        self.W2 = [[0.0] * HIDDEN for _ in range(2)]
        self.b2 = [0.0, 0.0]

    def forward(self, x):
        self.x = x
        self.a = [
            1.0 / (1.0 + math.exp(-(w[0] * x[0] + w[1] * x[1] + b)))
            for w, b in zip(self.W1, self.b1, strict=True)
        ]
        return [sum(w * a for w, a in zip(row, self.a, strict=True)) + b for row, b in
                zip(self.W2, self.b2, strict=True)]  # fmt: skip

    def train(self, e):
        """Eqs. (3)-(4) then (1)-(2): S2 = -2 e, S1 = a (1 - a) W2^T S2 (W2 before the update)."""
        S2 = [-2.0 * e[0], -2.0 * e[1]]
        S1 = [
            a * (1 - a) * (self.W2[0][i] * S2[0] + self.W2[1][i] * S2[1])
            for i, a in enumerate(self.a)
        ]
        for i in range(HIDDEN):
            for j in range(2):
                self.W1[i][j] -= ALPHA * S1[i] * self.x[j]
            self.b1[i] -= ALPHA * S1[i]
        for o in range(2):
            for i in range(HIDDEN):
                self.W2[o][i] -= ALPHA * S2[o] * self.a[i]
            self.b2[o] -= ALPHA * S2[o]

    def norm(self) -> float:
        flat = [w for row in self.W1 for w in row] + self.b1
        flat += [w for row in self.W2 for w in row] + self.b2
        return math.sqrt(sum(w * w for w in flat))


def control(t, q, v, net):
    """The paper's V = V_pd + V_ffc + V_ct + V_nn [V], then one update with e = V_pd; returns
    (V, V_pd, V_ffc, V_ct, V_nn, e_m) per joint."""
    qd, vd, ad, jd = reference(t)
    m11, m12, m22, hg1, hg2 = arm_terms(NOMINAL, qd, qd, vd, vd)
    tau_ct = (m11 * ad + m12 * ad + hg1, m12 * ad + m22 * ad + hg2)  # both joints: q_d' = vd
    y = net.forward(q)
    out = []
    for j in range(2):
        n = N[j]
        th1, th2, th3 = n * vd, n * ad, n * jd
        v_ffc = (R_ * (JM_ * th2 + BM_ * th1) + L_ * (JM_ * th3 + BM_ * th2)) / K_ + K_ * th1
        v_ct = R_ / K_ / n * tau_ct[j]
        em, dem = n * (qd - q[j]), n * (vd - v[j])
        v_pd = KP[j] * em + KD[j] * dem
        out.append((v_pd + v_ffc + v_ct + y[j], v_pd, v_ffc, v_ct, y[j], em))
    net.train([out[0][1], out[1][1]])
    return [list(col) for col in zip(*out, strict=True)]


def simulate():
    """Every control instant's (t, e_m, V_pd + V_ffc, dist_motor, |theta|) as arrays."""
    steps, sub = round(T_END / TS), round(TS / H)
    net = Network()
    V0 = control(0.0, (0.0, 0.0), (0.0, 0.0), net)[0]
    net = Network()  # the first call was only to get the initial currents
    x = (0.0, 0.0, 0.0, 0.0, V0[0] / R, V0[1] / R)  # at rest, i = V(0) / R
    log = {k: [] for k in ("t", "em", "v_pd_ffc", "dist_motor", "q", "nn_weight_norm")}
    for k in range(steps + 1):
        t = k * TS
        q, v, i = x[0:2], x[2:4], x[4:6]
        V, v_pd, v_ffc, v_ct, v_nn, em = control(t, q, v, net)
        acc = accel(*x, load(t))  # at the control instant, under the voltage applied from it
        dist = []
        for j in range(2):
            n = N[j]
            tau_load = n * K * i[j] - n * n * BM * v[j] - n * n * JM * acc[j]
            dist.append(K / R * (v_ct[j] + v_nn[j]) - tau_load / n)
        log["t"].append(t)
        log["em"].append(em)
        log["v_pd_ffc"].append([v_pd[j] + v_ffc[j] for j in range(2)])
        log["dist_motor"].append(dist)
        log["q"].append(q)
        log["nn_weight_norm"].append(net.norm())
        if k < steps:
            for s in range(sub):
                x = rk4(x, V[0], V[1], load(t + s * H), H)
    return {key: np.array(val) for key, val in log.items()}


def window(t, t0, t1):
    return (t >= t0 - 1e-9) & (t < t1 - 1e-9)


def metrics(log) -> dict:
    """The metrics of the run, by the definitions of docs/reconstruction.md."""
    t = log["t"]
    m = {}
    for name, (t0, t1) in (
        ("dwell_before", (4.5, 5.0)),
        ("ramp", (2.5, 2.95)),
        ("dwell_after", (9.5, 10.0)),
    ):
        w = window(t, t0, t1)
        m[f"em_maxabs_{name}_rad"] = np.abs(log["em"][w]).max(axis=0)
        m[f"em_mean_{name}_rad"] = log["em"][w].mean(axis=0)
        m[f"dist_motor_mean_{name}_Nm"] = log["dist_motor"][w].mean(axis=0)
        m[f"v_pd_ffc_mean_{name}_V"] = log["v_pd_ffc"][w].mean(axis=0)
    m["em_maxabs_run_rad"] = np.abs(log["em"]).max(axis=0)
    m["nn_weight_norm_max"] = np.array([log["nn_weight_norm"].max()])
    m["nn_weight_norm_final"] = np.array([log["nn_weight_norm"][-1]])
    # elimination: from when on dist_motor stays within 5 % of |tau_d| / n of its mean over
    # [4.9, 5.0), up to 1 s after the step
    base = log["dist_motor"][window(t, STEP_T - 0.1, STEP_T)].mean(axis=0)
    after = window(t, STEP_T, STEP_T + 1.0)
    dev = np.abs(log["dist_motor"][after] - base)
    elim = []
    for j in range(2):
        outside = np.flatnonzero(dev[:, j] > 0.05 * abs(STEP_TAU) / N[j])
        elim.append(t[after][outside[-1] + 1] - STEP_T)
    m["elimination_time_s"] = np.array(elim)
    return m


@pytest.fixture(scope="module")
def mine():
    log = simulate()
    return log, metrics(log)


def atol(signal: str) -> float:
    return REL_ROUND * SCALE[signal]


def test_every_logged_sample_agrees(mine, notc_disturbed_run):
    log, _ = mine
    result = notc_disturbed_run
    assert result.status == "ok"
    np.testing.assert_allclose(result.time, log["t"], rtol=0, atol=1e-12)
    lib = {
        "q": result["q"],
        "em": result["em"],
        "v_pd_ffc": result["v_pd"] + result["v_ffc"],
        "dist_motor": result["dist_motor"],
        "nn_weight_norm": result["nn_weight_norm"],
    }
    for name, values in lib.items():
        assert np.abs(log[name]).max() < SCALE[name]  # the scales above hold
        np.testing.assert_allclose(values, log[name], rtol=0, atol=atol(name), err_msg=name)


def test_metrics_agree(mine, notc_disturbed_run):
    log, want = mine
    got = notc_disturbed_run.metrics
    assert got["elimination_time_s"] == want["elimination_time_s"].tolist()
    for key, value in want.items():
        if key == "elimination_time_s":
            continue
        signal = next(name for name in SCALE if key.startswith(name))
        have = np.atleast_1d(np.asarray(got[key], dtype=float))
        np.testing.assert_allclose(have, value, rtol=0, atol=atol(signal), err_msg=key)


def test_elimination_time_is_not_a_tie(mine):
    """The deviations from the pre-step mean stay at least 100 atol away from the 5 % threshold
    around the last crossing, so rounding cannot move the elimination sample."""
    log, want = mine
    t, d = log["t"], log["dist_motor"]
    base = d[window(t, STEP_T - 0.1, STEP_T)].mean(axis=0)
    for j in range(2):
        k_end = int(round((STEP_T + want["elimination_time_s"][j]) / TS))
        near = slice(k_end - 5, k_end + 5)
        dev = np.abs(d[near, j] - base[j])
        assert np.abs(dev - 0.05 * abs(STEP_TAU) / N[j]).min() > 100 * atol("dist_motor")


def test_the_independent_run_shows_the_paper_claims(mine):
    """The run written here shows the paper's claims by itself (docs/reconstruction.md): |e_m|
    below 0.006 rad in every window and the step eliminated within about 0.01 s; and the
    compared values are not all round-off: the shoulder's window errors, the ramp's
    disturbance torque and PD + FFC voltage are far above their atol."""
    _, m = mine
    for name in ("dwell_before", "ramp", "dwell_after"):
        assert np.all(m[f"em_maxabs_{name}_rad"] < 0.006)
        assert m[f"em_maxabs_{name}_rad"][0] > 1e3 * atol("em")
    assert np.all((m["elimination_time_s"] > 0.0) & (m["elimination_time_s"] <= 0.0105))
    assert np.all(np.abs(m["dist_motor_mean_ramp_Nm"]) > 1e3 * atol("dist_motor"))
    assert np.all(np.abs(m["v_pd_ffc_mean_ramp_V"]) > 1e3 * atol("v_pd_ffc"))
