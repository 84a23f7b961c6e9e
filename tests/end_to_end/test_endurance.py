"""A 400 s NOTC run of the paper arm with repeated moves and load steps (20 cycles) stays stable,
with bounded weights (the 3600 s run with and without leakage is experiments/endurance.py)."""

import numpy as np
import pytest

from notc_pin.apps.runner import run
from notc_pin.scenarios.catalogue import endurance_scenario

pytestmark = pytest.mark.slow  # end-to-end runs: `pytest -m "not slow"` skips them


@pytest.mark.slow
def test_400_s_of_moves_and_steps_stay_stable_with_bounded_weights():
    res = run(endurance_scenario(400.0, period=20.0))
    assert res.status == "ok", res.message
    assert res.time[-1] == pytest.approx(400.0)
    t, w, em = res.time, res["nn_weight_norm"], np.abs(res["em"])
    first = (t >= 0.0) & (t < 20.0)
    last = (t >= 380.0) & (t < 400.0)
    # every cycle is tracked as well at the end as at the start: the transients at segment
    # changes (motor side, rad) do not grow by more than 20 %
    assert np.all(em[last].max(axis=0) <= 1.2 * em[first].max(axis=0))
    # the final dwell is tracked far inside the paper's 0.006 rad
    assert max(res.metrics["em_maxabs_dwell_after_rad"]) < 1e-4
    # bounded weights: the norm drifts by less than 20 % over 20 cycles
    assert w[last].max() < 1.2 * w[first].max()
    assert np.all(np.isfinite(w))
