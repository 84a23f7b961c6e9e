"""`compare` on the hand-written arms (no diverged row) and its report of diverged runs."""

import inspect
import math
import os
from pathlib import Path

import numpy as np
import pytest

from notc_pin.apps.cli import main
from notc_pin.apps.compare import TimedController, compare
from notc_pin.control.base import Controller
from notc_pin.errors import ConfigError

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["arm3.urdf", "arm4.urdf"])
def test_hand_written_arms_do_not_diverge(arm, tmp_path):
    """Before the set-up's sampled design these arms diverged in every row within 30 ms."""
    rows = compare(
        str(DATA / arm),
        ["friction", "fast"],  # 0.3 s: the step and the payload at 5 s would be outside the run
        ["ct", "notc", "pid", "ctc", "slotine-li"],
        tmp_path,
        duration=0.3,
        plots=False,
    )
    assert [r["status"] for r in rows] == ["ok"] * 10
    # the reference's excursion is 0.3 rad: tracking stays well inside it
    assert max(r["max_err_rad"] for r in rows) < 0.3


def test_diverged_run_shows_its_reason_and_fails_the_command(tmp_path, capsys):
    """A Slotine-Li adaptation gain far too high diverges: the table and the summary name the
    signal, joint and time; the exit status is 1, 0 with --allow-diverged."""
    argv = [
        "compare",
        "--robot",
        "paper",
        "--scenarios",
        "paper",
        "--controllers",
        "slotine-li",
        "--duration",
        "5.5",  # the step at 5 s inside the run; the run diverges long before
        "--no-plots",
        "--quiet",
        "--adaptation-gain",
        "1e9",
        "--out",
        str(tmp_path / "a"),
    ]
    old = os.umask(0o022)
    try:
        assert main(argv) == 1
    finally:
        os.umask(old)
    for name in ("compare.csv", "compare.md"):  # the usual permissions, not a temp file's 0600
        assert (tmp_path / "a" / name).stat().st_mode & 0o777 == 0o644
    out = capsys.readouterr()
    table = (tmp_path / "a" / "compare.md").read_text()
    assert "diverged:" in table and " at t=" in table
    assert out.out == ""  # --quiet: only the reason of the exit status, on stderr
    assert out.err.startswith("1 of 1 runs did not end ok")
    argv[-1] = str(tmp_path / "b")
    assert main([*argv, "--allow-diverged"]) == 0


class _Hooked(Controller):
    """A constant command that records the loop's optional calls."""

    def __init__(self):
        super().__init__(nv=1)
        self.calls = []

    def reset(self):
        pass

    def step(self, t, q, v):
        return np.array([30.0])

    def prepare(self, times):
        self.calls.append(("prepare", len(times)))

    def applied(self, voltage, command=None):
        self.calls.append(("applied", float(voltage[0]), float(command[0])))


class _Plain(_Hooked):
    applied = None  # no hook: the loop must find none


def test_timed_controller_passes_the_drive_hooks_to_the_controller():
    """Under a drive the loop calls ``applied`` (anti-windup, NOTC's freeze): the timing
    wrapper of compare must offer the controller's own hook, with its ``command`` parameter."""
    inner = _Hooked()
    timed = TimedController(inner)
    timed.prepare(np.zeros(3))
    timed.applied(np.array([24.0]), np.array([30.0]))
    assert inner.calls == [("prepare", 3), ("applied", 24.0, 30.0)]
    assert "command" in inspect.signature(timed.applied).parameters
    assert getattr(TimedController(_Plain()), "applied", None) is None


class _Stackable(_Hooked):
    @classmethod
    def stack(cls, controllers):
        out = cls()
        out.batch = len(controllers)
        return out


def test_timed_controllers_stack_as_their_inner_ones_and_share_one_timer():
    """In a batch the loop stacks the timed controllers: the inner class stacks (or refuses,
    and the batch runs one by one), and every run's timer points at the batch's."""
    a, b = TimedController(_Stackable()), TimedController(_Stackable())
    both = TimedController.stack([a, b])
    assert isinstance(both, TimedController) and isinstance(both.inner, _Stackable)
    assert both.batch == 2 and a.batch_timer is both and b.batch_timer is both
    both.step(0.0, np.zeros((2, 1)), np.zeros((2, 1)))
    assert both.calls == 1 and both.mean_step_us(2) == both.mean_step_us() / 2
    with pytest.raises(ConfigError, match="does not run in a batch"):
        TimedController.stack([TimedController(_Plain()), TimedController(_Plain())])


@pytest.mark.parametrize("robot", ["paper", str(DATA / "arm3.urdf")])
def test_compare_scenarios_take_gears_and_gains_from_the_setup(robot):
    """compare has no gear or gain rule of its own: every scenario it runs carries the set-up's
    gear ratios (true and controller's motors) and PD gains."""
    from notc_pin.scenarios.catalogue import scenario_set
    from notc_pin.scenarios.setups import setup_for

    s = setup_for(robot, check=False)
    scenarios = scenario_set(s)
    assert set(scenarios) == {"structured", "paper", "payload", "friction", "fast", "noise", "ndof"}
    for sc in scenarios.values():
        assert tuple(m.n for m in sc.true_motors) == s.gears
        assert tuple(m.n for m in sc.model_motors) == s.gears
        assert (sc.kp, sc.kd) == (s.kp, s.kd)


def _trapezoid(y, t):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


@pytest.mark.slow
def test_compare_tables_carry_the_energy_and_iae_columns(tmp_path):
    """energy_J and copper_J are the joints' sum, iae_rad_s the worst joint, each against a
    trapezoid over the saved run's CSV; a cell without a value (no step: no torque elimination,
    no supply: no clipping) is empty in compare.csv and '-' in compare.md."""
    import csv
    import json

    rows = compare(
        "paper", ["paper", "friction"], ["ct"], tmp_path, duration=5.5, plots=False, save_runs=True
    )
    table = list(csv.DictReader((tmp_path / "compare.csv").open()))
    assert [r["scenario"] for r in table] == ["paper", "friction"]
    for row, cells in zip(rows, table, strict=True):
        stem = tmp_path / "runs" / f"{row['scenario']}-ct"
        d = np.genfromtxt(f"{stem}.csv", delimiter=",", names=True)
        motors = json.loads(Path(f"{stem}.json").read_text())["config"]["scenario"]["true_motors"]
        t = d["t"]
        energy = sum(_trapezoid(d[f"voltage{k}"] * d[f"current{k}"], t) for k in (1, 2))
        copper = sum(
            _trapezoid(mo["R"] * d[f"current{k}"] ** 2, t) for k, mo in enumerate(motors, start=1)
        )
        iae = max(_trapezoid(np.abs(d[f"q_des{k}"] - d[f"q{k}"]), t) for k in (1, 2))
        for key, want in (("energy_J", energy), ("copper_J", copper), ("iae_rad_s", iae)):
            assert row[key] == pytest.approx(want, rel=1e-3), key
            assert float(cells[key]) == row[key]  # every digit in the CSV
        assert cells["clipped_s"] == "" and row["clipped_s"] is None  # no supply
    assert rows[0]["torque_elim_s"] == math.inf and table[0]["torque_elim_s"] == "never"
    assert rows[1]["torque_elim_s"] is None and table[1]["torque_elim_s"] == ""
    md = (tmp_path / "compare.md").read_text()
    assert "| energy [J] | copper [J] | IAE [rad s] |" in md
    friction = next(line for line in md.splitlines() if line.startswith("| friction | ct |"))
    cells = [c.strip() for c in friction.strip("|").split("|")]
    assert cells[5] == "-"  # torque elim.
    assert cells[9] == f"{rows[1]['energy_J']:#.4g}"
