"""The benchmark's floors: the batch's own ABA calls (as many abaInParallel calls, of the same
sizes and threads, as a batched run makes) and the single run's own calls."""

from __future__ import annotations

import pinocchio as pin
import pytest

from notc_pin.apps.bench import (
    batch_aba_floor,
    batch_bench,
    batch_scenarios,
    bench,
    own_calls_floor,
    paper_case,
)
from notc_pin.scenarios.scenario import build


def _plants(name: str, B: int, duration: float = 0.01):
    builds = [build(sc) for sc in batch_scenarios(name, B, duration)]
    return [b.plant for b in builds], builds[0].settings


def test_the_aba_floor_makes_the_batchs_calls_and_counts_them(monkeypatch):
    """One shared model: one call of B columns per stage; one model per run: one call of one
    column per side-by-side model (16 paper arms in each); 4 stages per sub-step."""
    made = []
    real = pin.abaInParallel

    def counting(threads, pool, q, v, tau, a):
        made.append((threads, q.shape[1], pool.getModel(0).nv))
        return real(threads, pool, q, v, tau, a)

    monkeypatch.setattr(pin, "abaInParallel", counting)
    plants, settings = _plants("paper", 5)
    calls, n, what = batch_aba_floor(plants, settings)
    assert n == 4 * settings.substeps * settings.control_steps
    assert what.startswith(f"{n} x 1 abaInParallel call(s) of 5 column(s)")
    made.clear()  # (building the set-up ran simulations too)
    calls(3)
    assert made == [(1, 5, 2)] * 3
    made.clear()
    plants, settings = _plants("perturbation", 20)  # 16 + 4 arms side by side
    calls, n, what = batch_aba_floor(plants, settings)
    made.clear()
    calls(1)
    assert sorted(made) == [(1, 1, 8), (1, 1, 32)]
    assert "2 abaInParallel call(s) of 1 column(s)" in what


@pytest.mark.slow
def test_batch_bench_prints_the_ratio_to_its_aba_floor():
    lines = []
    rows = batch_bench(("paper",), B=3, serial=1, duration=0.02, log=lines.append)
    assert rows[0]["aba_floor_cpu_s"] > 0 and rows[0]["ratio_to_aba_floor"] > 0
    assert rows[0]["largest_difference"] == 0.0
    assert any(line.startswith("paper: batched / ABA floor = ") for line in lines)
    assert any(line.startswith("paper: ABA floor (") for line in lines)


def test_the_single_runs_own_calls_and_the_bench_line():
    case = paper_case(0.02)
    wall, cpu = own_calls_floor(case, repeats=1)
    assert wall > 0 and cpu >= 0
    lines = []
    rows = bench(("paper",), repeats=1, duration=0.02, log=lines.append)
    assert rows[0]["own_calls_floor_s"] > 0
    assert "run / own calls = " in lines[0]
