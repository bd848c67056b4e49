"""``mppi-accel sweep``: campaigns on a dask LocalCluster, resume, failures, bad input; variants; mismatch.

Cheap by design: 0.5 s flights (25 control steps) at N = 16 on the golden engine, one 2-worker
LocalCluster shared by the module.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from host.cli import main
from host.closed_loop import fly
from host.engines import GoldenEngine
from host.plant import Plant, PlantConfig, hover_state
from host.scenario import FIELDS, load_scenario
from host.sweep import expand_runs, open_client, parse_grid, run_campaign, write_summary
from host.sweep.variants import KEEP_OUT_M, OBSTACLE_SCALE, OBSTACLE_SHIFT_M, TARGET_JITTER_M, draw_variant
from hw.kernel.quadrotor import QuadrotorParams

QUICK = {"duration_s": 0.5, "rollouts": 16}


@pytest.fixture(scope="module")
def client():
    with open_client(workers=2) as (dask_client, executor):
        assert executor == {"kind": "LocalCluster", "workers": 2, "threads_per_worker": 1, "memory_limit": "4GiB"}
        yield dask_client


def _files(folder):
    return sorted(folder.glob("*.json")) if folder.is_dir() else []


# ---- a small campaign ------------------------------------------------------------------------------

def test_small_sweep_summary_matches_run_files(client, tmp_path):
    runs = expand_runs(["reach"], [1, 2], overrides=QUICK, randomize=["target"])
    done = run_campaign(runs, tmp_path, client, progress=False)
    assert (done["executed"], done["skipped"], done["failed"]) == (2, 0, [])
    cells = write_summary(tmp_path, {"kind": "LocalCluster", "workers": 2})
    records = [json.loads(p.read_text()) for p in _files(tmp_path / "runs")]
    assert [r["run_id"] for r in records] == sorted(r.run_id for r in runs)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["executor"]["workers"] == 2 and summary["cells"] == cells and len(cells) == 1
    cell = cells[0]
    final = sorted(r["metrics"]["final_error_m"] for r in records)
    assert (cell["runs"], cell["finished"], cell["failed"], cell["N"]) == (2, 2, 0, 16)
    assert cell["successes"] == sum(r["success"] for r in records)
    assert cell["final_error_m"] == {"median": final[0], "p90": final[1]}        # inverted CDF of 2 values
    assert cell["nonfinite_costs"] == sum(r["metrics"]["nonfinite_costs"] for r in records)
    assert cell["params"] == QUICK and cell["randomize"] == ["target"] and cell["seeds"] == [1, 2]
    assert (tmp_path / "summary.md").read_text().count("| reach, random target, duration_s=0.5 | 16 | 2 |") == 1
    assert (tmp_path / "success.png").stat().st_size > 1000
    # The worker flew exactly the recorded variant: the same flight here gives the same numbers.
    first = records[0]
    assert first["scenario"]["target"] == first["variant"]["target"] != [0.5, 0.5, 0.5]
    scenario = load_scenario("reach", {**QUICK, "seed": 1, "plant.disturbance_seed": 1, **first["variant"]})
    flight = fly(scenario, GoldenEngine(scenario.array_config()), progress=False)
    assert np.linalg.norm(flight.states[-1, :3] - scenario["target"]) == first["metrics"]["final_error_m"]


def test_sweep_command_on_an_existing_scheduler(client, tmp_path, capsys):
    address = client.scheduler.address
    argv = ["sweep", "reach", "--out", str(tmp_path), "--seeds", "2", "--set", "duration_s=0.5",
            "--grid", "rollouts=8,16", "--scheduler", address, "--quiet"]
    assert main(argv) == 0
    assert "4 runs executed (0 failed), 0 already done" in capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["executor"] == {"kind": "scheduler", "address": address, "workers": 2}
    assert [(c["N"], c["runs"]) for c in summary["cells"]] == [(8, 2), (16, 2)]
    assert len(_files(tmp_path / "runs")) == 4
    assert main(argv) == 0 and "0 runs executed (0 failed), 4 already done" in capsys.readouterr().out


def test_interrupted_sweep_resumes_without_rerunning(client, tmp_path):
    """Kill a running ``mppi-accel sweep`` after its first run file; the rerun runs only the rest."""
    command = [sys.executable, "-m", "host.cli", "sweep", "reach", "--out", str(tmp_path), "--seeds", "8",
               "--set", "duration_s=0.5", "--set", "rollouts=16", "--workers", "1", "--quiet"]
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not _files(tmp_path / "runs") and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    before = {p.name: p.stat().st_mtime_ns for p in _files(tmp_path / "runs")}
    assert 1 <= len(before) < 8, "the sweep was not interrupted mid-way"
    for path in _files(tmp_path / "runs"):
        json.loads(path.read_text())                     # whole records only, never half-written
    runs = expand_runs(["reach"], range(1, 9), overrides=QUICK)
    done = run_campaign(runs, tmp_path, client, progress=False)
    assert (done["executed"], done["skipped"]) == (8 - len(before), len(before))
    after = {p.name: p.stat().st_mtime_ns for p in _files(tmp_path / "runs")}
    assert len(after) == 8 and all(after[name] == t for name, t in before.items())
    assert run_campaign(runs, tmp_path, client, progress=False)["executed"] == 0


def test_failing_run_is_reported_not_lost(client, tmp_path):
    """A plant that diverges (inertia 1e-6 of the model's) fails twice and lands in the summary."""
    runs = expand_runs(["reach"], [1], grid={"plant.inertia_scale": [1.0, 1e-6]}, overrides=QUICK)
    done = run_campaign(runs, tmp_path, client, progress=False)
    assert done["executed"] == 2 and len(done["failed"]) == 1
    cells = write_summary(tmp_path, {})
    bad = next(c for c in cells if c["params"]["plant.inertia_scale"] == 1e-6)
    good = next(c for c in cells if c["params"]["plant.inertia_scale"] == 1.0)
    assert (bad["runs"], bad["finished"], bad["failed"], bad["success_rate"]) == (1, 0, 1, 0.0)
    assert re.search(r"FlightDiverged: plant state non-finite from t = [0-9.]+ s", bad["failures"][0]["error"])
    assert (good["runs"], good["failed"]) == (1, 0)
    record = json.loads(_files(tmp_path / "failures")[0].read_text())
    assert record["attempts"] == 2 and "Traceback" in record["traceback"]
    assert "FlightDiverged" in (tmp_path / "summary.md").read_text()
    assert run_campaign(runs, tmp_path, client, progress=False)["executed"] == 1     # failures are tried again


# ---- bad input: clear errors before any worker starts --------------------------------------------

@pytest.mark.parametrize("item, message", [
    ("rollouts", "expected KEY=V1,V2"), ("rollouts=", "expected KEY=V1,V2"),
    ("rollouts=50,,100", "empty value"), ("target=[0.1,0.2", "unbalanced"),
    ("rolouts=50,100", "rolouts: unknown scenario field"), ("seed=1,2", "set by the sweep from --seeds"),
])
def test_bad_grid_is_refused(item, message):
    with pytest.raises(ValueError, match=message):
        parse_grid([item])


def test_grid_values_parse_like_set_values():
    grid = parse_grid(["rollouts=50,100", "target=[0.1,0.2,0.3],[0.4,0.5,0.6]", "sampling=paper,standard"])
    assert grid == {"rollouts": [50, 100], "target": [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]],
                    "sampling": ["paper", "standard"]}
    assert len(expand_runs(["reach"], [1, 2, 3], grid=grid)) == 2 * 2 * 2 * 3
    with pytest.raises(ValueError, match="rollouts given both in --grid and --set"):
        expand_runs(["reach"], [1], grid=grid, overrides={"rollouts": 10})


def test_run_ids_survive_a_field_added_with_its_default(monkeypatch):
    ids = lambda **over: [r.run_id for r in expand_runs(["reach", "obstacle"], [1, 2], overrides=over)]
    plain = ids()
    assert len(set(plain)) == 4
    # a field added after a campaign, whose default flies as before, keeps the campaign's ids ...
    monkeypatch.setitem(FIELDS, "integral.leak", ("float", 0.0, "nonneg", "a field added later"))
    assert load_scenario("reach").values["integral.leak"] == 0.0
    assert ids() == plain
    # ... and any other value of it gives new ones; the seed stays out of the cell
    assert not set(ids(**{"integral.leak": 0.5})) & set(plain)
    assert not set(ids(h=21.0)) & set(plain)
    assert len({r.run_id.split("-")[-1] for r in expand_runs(["reach"], [1, 2, 3])}) == 1


@pytest.mark.parametrize("argv, message", [
    (["--grid", "rollouts=50;100"], "is not a TOML value"),
    (["--grid", "rollouts=50,1.5"], "'rollouts' must be an integer"),
    (["--set", "plant.mas_scale=1.1"], "unknown scenario field"),
    (["--randomize", "obstacle"], "has no obstacle"),
    (["--randomize", "wind"], "expected one of target, obstacle"),
    (["--scheduler", "tcp://127.0.0.1:9"], "no scheduler reachable within"),
    (["--scheduler", "nowhere"], "expected tcp://HOST:PORT"),
    (["--engine", "modelsim"], "unknown engine"),
])
def test_bad_sweep_input_fails_before_any_run(tmp_path, capsys, argv, message):
    assert main(["sweep", "reach", "--out", str(tmp_path / "out"), "--quiet", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# ---- randomized variants ---------------------------------------------------------------------------

def test_obstacle_variants_are_seeded_within_range_and_keep_start_and_target_clear():
    scenario = load_scenario("obstacle")
    lo0, hi0 = (np.asarray(v) for v in scenario.obstacle)
    inflate = QuadrotorParams().radius_m + scenario["obstacle.margin_m"] + KEEP_OUT_M
    seen = set()
    for seed in range(1, 101):
        variant = draw_variant(scenario, ["obstacle", "target"], seed)
        assert variant == draw_variant(scenario, ["obstacle", "target"], seed)
        lo, hi, target = (np.asarray(variant[k]) for k in ("obstacle.lo", "obstacle.hi", "target"))
        assert np.all(np.abs((lo + hi) / 2 - (lo0 + hi0) / 2) <= np.asarray(OBSTACLE_SHIFT_M) + 1e-12)
        scale = (hi - lo) / (hi0 - lo0)
        assert all(a - 1e-9 <= s <= b + 1e-9 for s, (a, b) in zip(scale, OBSTACLE_SCALE))
        assert np.all(np.abs(target - scenario["target"]) <= TARGET_JITTER_M)
        for point in (np.asarray(scenario["initial_position"]), target):
            assert np.any(point < lo - inflate) or np.any(point > hi + inflate)
        seen.add(tuple(lo))
    assert len(seen) == 100
    assert draw_variant(scenario, [], 3) == {}


# ---- plant mismatch keys -----------------------------------------------------------------------------

def test_thrust_scale_acts_on_thrust_and_roll_pitch_torques():
    hover = [QuadrotorParams().mass_kg * QuadrotorParams().gravity_m_s2, 0.0, 0.0, 0.0]
    strong = Plant(config=PlantConfig(thrust_scale=1.1)).hold(hover_state(), hover, 0.2)
    light = Plant(config=PlantConfig(mass_scale=1 / 1.1)).hold(hover_state(), hover, 0.2)
    assert strong[2] > 0.01 and np.allclose(strong, light, rtol=0, atol=1e-12)
    roll = [hover[0], 1e-3, 1e-3, 1e-3]
    rates = Plant(config=PlantConfig(thrust_scale=2.0)).hold(hover_state(), roll, 0.01)[10:13]
    base = Plant().hold(hover_state(), roll, 0.01)[10:13]
    assert np.allclose(rates[:2] / base[:2], 2.0, rtol=1e-3) and np.isclose(rates[2], base[2], rtol=1e-6)


def test_measurement_noise_is_seeded_per_group_and_reaches_the_controller():
    x = hover_state((0.1, 0.2, 0.3))
    assert Plant().measure(x) is not None and np.array_equal(Plant().measure(x), x)
    config = PlantConfig(measurement_noise=(0.01, 0.1, 0.0, 1.0), disturbance_seed=4)
    plant = Plant(config=config)
    seen = np.array([plant.measure(x) for _ in range(2000)]) - x
    assert np.allclose(seen[:, 0:3].std(axis=0), 0.01, rtol=0.1) and np.allclose(seen[:, 3:6].std(axis=0), 0.1, rtol=0.1)
    assert np.allclose(seen[:, 10:13].std(axis=0), 1.0, rtol=0.1) and np.all(seen[:, 6:10] == 0)
    assert np.array_equal(Plant(config=config).measure(x), seen[0] + x)
    noisy = load_scenario("reach", {**QUICK, "plant.measurement_noise": [0.01, 0, 0, 0]})
    clean = load_scenario("reach", QUICK)
    flights = [fly(s, GoldenEngine(s.array_config()), progress=False) for s in (noisy, clean)]
    assert not np.array_equal(flights[0].commands, flights[1].commands)
