"""The arithmetic of the folded-fit benches: ECP5 array prediction (bench/implement_folded.py) and the
U55C area/throughput composition (bench/area_throughput.py), on hand-made rows (no tool runs)."""

import argparse
import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _bench(name):
    spec = importlib.util.spec_from_file_location(name, REPO / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _row(stage, budget, lut4, mult18, fmax, ii, latency, dp16kd=0):
    return {"stage": stage, "budget": budget, "core_latency": "max", "fits": True, "lut4": lut4, "ff": 2 * lut4,
            "mult18": mult18, "dp16kd": dp16kd, "fmax_mhz": fmax, "ii": ii, "latency_cycles": latency}


def test_predict_adds_the_parts_and_times_n200():
    bench = _bench("implement_folded")
    small, big = {"addsub": 1, "mul": 1, "cmp": 1}, {"addsub": 16, "mul": 16, "cmp": 2}
    glue = {"stage": "glue", "lut4": 1000, "ff": 2000, "mult18": 0, "dp16kd": 50}
    rows = [glue, _row("rollout", small, 8000, 4, 100.0, 81, 494), _row("terminal", small, 4000, 4, 120.0, 40, 288),
            _row("rollout", big, 80000, 64, 90.0, 6, 122), _row("terminal", big, 20000, 52, 95.0, 3, 96)]
    a, b = bench.predict(rows, "ecp5-85")
    assert a["lut4"] == 13000 and a["mult18"] == 8 and a["dp16kd"] == 50 and a["fits"]
    assert a["fmax_mhz"] == 100.0                                     # the slower of the two datapaths
    # P = 1, H = S = 25: loop L = 81 * ceil(495 / 81) = 567 cycles holds 7 rollouts; 200 = 28 groups of 7 + 4
    L = 567
    assert a["cycles_n200"] == 1 + 80 + (28 * 25 * L + 3 * 81) + 25 * L + 1 + 288
    assert a["iteration_ms_n200"] == pytest.approx(a["cycles_n200"] / 100e3, abs=1e-3)
    assert b["lut4"] == 101000 and not b["fits"]                      # 83,640 LUT4 on the LFE5U-85F


def test_budget_argument_forms_and_errors():
    bench = _bench("implement_folded")
    assert bench.budget_arg("4,4,1") == {"addsub": 4, "mul": 4, "cmp": 1}
    assert bench.budget_arg("addsub=2,mul=3,cmp=1") == {"addsub": 2, "mul": 3, "cmp": 1}
    assert bench.budget_arg("spatial") is None
    with pytest.raises(argparse.ArgumentTypeError, match="three counts"):
        bench.budget_arg("4,4")
    with pytest.raises(argparse.ArgumentTypeError, match="-1"):
        bench.budget_arg("4,-1,1")


def test_compose_counts_pipelines_stages_and_steps():
    bench = _bench("area_throughput")
    rest = {"luts": 1000, "dsps": 0}
    row = bench.compose((2, 5, 5), rest, {"luts": 300, "dsps": 5, "ii": 11, "budget": "8,8,1"}, {"luts": 100, "dsps": 3})
    assert row["datapath_luts"] == 2 * 5 * 300 + 2 * 100 and row["array_luts"] == 1000 + row["datapath_luts"]
    assert row["dsps"] == 2 * 5 * 5 + 2 * 3 and row["steps_per_cycle"] == pytest.approx(10 / 11)
    spatial = bench.compose((1, 25, 1), None, {"luts": 300, "dsps": 5, "budget": None}, {"luts": 100, "dsps": 3})
    assert spatial["steps_per_cycle"] == 25 and spatial["ii"] == 1 and spatial["array_luts"] is None
