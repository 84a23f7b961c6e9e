"""A plugin file for tests: it registers a set-up NAME (the paper arm with its PD gains scaled)
and a controller NAME-p (a P law on the motor angle, with no batched form)."""

from __future__ import annotations

from pathlib import Path

PLUGIN = '''
from dataclasses import replace

import numpy as np

import notc_pin as nc
from notc_pin.scenarios.setups import paper_setup


@nc.register_setup("{name}", description="the paper arm, PD gains x scale", robots=("paper",))
def soft(robot, *, duration=10.0, check=True, scale=0.5):
    s = paper_setup(False, duration)
    joints = tuple(replace(j, kp=j.kp * scale, kd=j.kd * scale) for j in s.joints)
    return replace(s, joints=joints, name="{name}")


class MotorP(nc.Controller):
    """V = kp e_m [V] on the motor-side error e_m = n (q_d - q) [rad]."""

    signal_names = ("v_pd", "em")

    def __init__(self, n, kp, reference):
        super().__init__(nv=len(n))
        self.n, self.kp, self.ref = np.asarray(n), np.asarray(kp), reference

    def reset(self):
        pass

    def step(self, t, q, v):
        self.signals["em"][:] = self.n * (self.ref.sample(t)[0] - q)
        self.signals["v_pd"][:] = self.kp * self.signals["em"]
        return self.signals["v_pd"].copy()


@nc.register_controller("{name}-p", description="P on the motor angle")
def motor_p(ctx):
    return MotorP(ctx.model_motors.n, ctx.scenario.kp, ctx.reference)
'''


def write_plugin(folder: Path, name: str, file: str | None = None) -> Path:
    """The plugin registering set-up ``name`` and controller ``name-p``, written into folder."""
    path = Path(folder) / (file or f"{name.replace('-', '_')}_plugin.py")
    path.write_text(PLUGIN.format(name=name))
    return path
