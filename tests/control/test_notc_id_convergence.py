"""notc-id on a 1-joint arm, whose inverse dynamics are known in closed form: the network's
prediction of the link torque converges to the closed form along the trajectory.

The arm: one revolute joint about y, a link of mass m with its centre of mass at c = (cx, 0, cz)
in the child frame and inertia I_yy about it, gravity g along -z. Its link torque is

    tau(q, q'') = (I_yy + m (cx^2 + cz^2)) q'' - m g (cx cos q + cz sin q)   [N m]

(no velocity term for one joint). The set-up's true arm is perturbed from the URDF (its mass is
not the file's), so the parameters are read from the true model the plant integrates; the
closed form is first checked against ``pinocchio.rnea`` of that model (minus the rotor inertia,
which the controller's motor model carries). The controller's motor model is set to the true
motors, so the torque the network is taught to predict is the arm's own.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from notc_pin.models import MotorBank
from notc_pin.scenarios.resolve import scenario
from notc_pin.scenarios.scenario import build
from notc_pin.sim import simulate

PENDULUM = """<?xml version="1.0"?>
<robot name="pendulum1">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.25 0 0.04"/><mass value="1.5"/>
      <inertia ixx="0.002" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="50" velocity="5"/>
  </joint>
</robot>
"""

#: the stated convergence: a-priori prediction error, RMS over the last 2 s of a 6 s run of the
#: fast sines, relative to the RMS link torque (measured 0.9 %; 7.2 % over the first 0.5 s)
LATE_RELATIVE_ERROR = 0.02


def _closed_form(model: pin.Model):
    inertia = model.inertias[1]
    m, c, I_yy = inertia.mass, inertia.lever, inertia.inertia[1, 1]
    g = -model.gravity.linear[2]
    J = I_yy + m * (c[0] ** 2 + c[2] ** 2)

    def tau(q, a):
        return J * a - m * g * (c[0] * np.cos(q) + c[2] * np.sin(q))

    return tau


def test_the_prediction_converges_to_the_closed_form_inverse_dynamics(tmp_path):
    urdf = tmp_path / "pendulum1.urdf"
    urdf.write_text(PENDULUM)
    sc = scenario("fast", robot=str(urdf), controller="notc-id", duration=6.0)
    sc = replace(sc, model_motors=sc.true_motors)
    b = build(sc)
    model = b.plant.model
    assert model.nv == 1
    tau = _closed_form(model)
    # the closed form is the true model's inverse dynamics (rotor inertia aside)
    data = model.createData()
    rng = np.random.default_rng(0)
    for q, v, a in rng.uniform(-2.0, 2.0, (20, 3)):
        rnea = pin.rnea(model, data, np.array([q]), np.array([v]), np.array([a]))[0]
        assert abs(rnea - model.armature[0] * a - tau(q, a)) < 1e-9
    assert abs(model.inertias[1].mass - 1.5) > 1e-3  # the true arm is not the file's

    r = simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options)
    assert r.status == "ok"
    # each period's sample (as the controller forms it): mid angle, mean speed, mean acceleration
    q, v = r["q"][:, 0], r["dq"][:, 0]
    q_mid, v_mean = 0.5 * (q[1:] + q[:-1]), 0.5 * (v[1:] + v[:-1])
    a = r["ddq_est"][1:, 0]
    motors = MotorBank(sc.model_motors)
    n, J_m, B_m = (np.array(getattr(motors, k))[0] for k in ("n", "J_m", "B_m"))
    # the network's prediction before its update: delivered link torque + identification error
    taught = r["tau_motor_est"][1:, 0] - n**2 * J_m * a - n**2 * B_m * v_mean
    predicted = taught + r["id_error"][1:, 0]
    truth = tau(q_mid, a)
    t = r.time[1:]

    def relative(lo, hi):
        k = (t >= lo) & (t < hi)
        return np.sqrt(np.mean((predicted[k] - truth[k]) ** 2) / np.mean(truth[k] ** 2))

    early, late = relative(0.0, 0.5), relative(4.0, 6.0)
    print(f"a-priori relative error: first 0.5 s {early:.4f}, 4-6 s {late:.4f}")
    assert late < LATE_RELATIVE_ERROR, (early, late)
    assert early > 2.0 * late, (early, late)  # it converged, it did not start there
    # what it was taught is the arm's torque (the delivered-torque estimate is right)
    k = t >= 1.0
    assert np.sqrt(np.mean((taught[k] - truth[k]) ** 2) / np.mean(truth[k] ** 2)) < 1e-3
