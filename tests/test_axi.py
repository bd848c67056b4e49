"""The AXI top (hw/bus) under cocotbext-axi: registers, every bus error, back-pressure on both
streams, irq, TLAST checking, soft reset mid-batch, and costs bit-exact (uint32) against the golden
model, on Verilator and Icarus. The cocotb side is :mod:`sim.axi_tb`."""

import json
import shutil
import subprocess
import time

import numpy as np
import pytest

from host.closed_loop import fly
from host.engines import GoldenEngine
from host.scenario import load_scenario, parse_overrides
from hw.bus import RegisterMap
from hw.config import ArrayConfig
from hw.rollout import build_array
from hw.rollout.loader import input_beats
from sim.engines import RTLEngine
from sim.runner import BUILD_ROOT, build, run_test

# The array of tests/test_array.py and tests/test_closed_loop.py (quadrotor P = 2, H = 6, S = 3, NMAX = 64).
SMALL_ARRAY = ["rollouts=64", "horizon=6", "array.pipelines=2", "array.stage_size=3"]
SHAPE = ArrayConfig(pipelines=2, horizon=6, stage_size=3, max_rollouts=8, model="double_integrator")


class Vector:
    """A params object for the engines: ``to_vector()`` of fixed float32 words."""

    def __init__(self, words):
        self.words = words

    def to_vector(self):
        return self.words


def make_batch(cfg, model, n, seed):
    rng = np.random.default_rng(seed)
    x0 = rng.normal(0, 1, model.nx).astype(np.float32)
    u = rng.normal(0, 1, (n, cfg.horizon, model.nu)).astype(np.float32)
    p = Vector(rng.uniform(0.1, 2.0, model.params.size).astype(np.float32))
    golden = GoldenEngine(cfg).costs(x0, u, p).view(np.uint32)
    return {"x0": x0.view(np.uint32).tolist(), "p": p.words.view(np.uint32).tolist(),
            "u": input_beats(u, cfg.stage_size).astype("<u4").tobytes().hex(), "golden": golden.tolist()}


@pytest.fixture(scope="module")
def design():
    return build_array(SHAPE)


@pytest.mark.parametrize("simulator", ["verilator", "icarus"])
def test_axi_top_with_cocotbext_axi(design, simulator, tmp_path, record_property):
    model = SHAPE.build_model()
    sizes = (SHAPE.max_rollouts, 3, 1, 5) if simulator == "verilator" else (SHAPE.max_rollouts, 1)   # Icarus: slower
    batches = [make_batch(SHAPE, model, n, seed) for seed, n in enumerate(sizes)]
    spec = {"regmap": design.regmap.to_dict(), "beat_bytes": 4 * design.layout.beat_words, "beats_per_rollout": SHAPE.stage_size, "nmax": SHAPE.max_rollouts,
            "nx": model.nx, "n_params": model.params.size, "batches": batches}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    files = design.library.write(BUILD_ROOT / "verilog" / "array" / SHAPE.tag)
    build_dir = BUILD_ROOT / "sim" / simulator / design.axi_top
    start = time.monotonic()
    runner = build(simulator, files, design.axi_top, build_dir)
    built = time.monotonic()
    run_test(runner, design.axi_top, "sim.axi_tb", build_dir, extra_env={"AXI_SPEC": str(tmp_path / "spec.json")},
             log_file=tmp_path / "axi_tb.log")
    print(f"{simulator}: build {built - start:.1f} s, tests {time.monotonic() - built:.1f} s")
    record_property("vectors", (f"AXI top costs on {simulator}", sum(len(b["golden"]) for b in batches) + 2 * 8))


def test_register_map_outputs(tmp_path):
    """The map's Markdown, JSON and C header agree on the offsets; a shape too big is refused."""
    model = SHAPE.build_model()
    rm = RegisterMap(SHAPE, model.nx, model.nu, model.params.size)
    regs = {r["name"]: r["offset"] for r in json.loads(rm.to_json())["registers"]}
    assert regs["MAGIC"] == 0 and regs["N"] == 0x48 and regs["X0_0"] == 0x100 and regs["PARAMS_1"] == 0x204
    assert len(set(regs.values())) == len(regs) and all(o % 4 == 0 for o in regs.values())
    header = rm.to_c_header()
    assert "#define MPPI_N_OFFSET 0x048u" in header and "#define MPPI_STATUS_DONE (1u << 1)" in header
    assert f"#define MPPI_PARAMS_COUNT {model.params.size}u" in header
    assert "| `0x048` | N | rw |" in rm.to_markdown()
    if shutil.which("cc"):                                  # the header is valid C an embedded host can use
        src = tmp_path / "use.c"
        src.write_text(header + "unsigned f(void) { return MPPI_PARAMS_OFFSET(MPPI_PARAMS_COUNT - 1u) + "
                       "MPPI_STATUS_DONE + MPPI_MAGIC_VALUE; }\n")
        subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-fsyntax-only", str(src)], check=True)
    with pytest.raises(ValueError, match="params of 1000 words do not fit the 896-word params window"):
        RegisterMap(SHAPE, 4, 2, 1000)


@pytest.mark.xdist_group("array_p2_h6_s3")                 # beside the native engine of this shape
def test_closed_loop_through_axi(record_property):
    """MPPI flown through the AXI top (RTLEngine bus="axi", cocotbext-axi on Verilator, with cost
    back-pressure) is byte-identical to the golden model over 30 control steps."""
    scenario = load_scenario("obstacle", parse_overrides(SMALL_ARRAY + ["duration_s=0.60"]))
    cfg = scenario.array_config()
    with GoldenEngine(cfg) as golden:
        expected = fly(scenario, golden, progress=False)
    with RTLEngine(cfg, "verilator", ready_probability=0.7, bus="axi") as rtl:
        flown = fly(scenario, rtl, progress=False)
        assert rtl.design.axi_top == f"mppi_axi_{cfg.tag}"
    assert expected.commands.shape == (30, 4)
    assert expected.commands.tobytes() == flown.commands.tobytes()
    assert expected.states.tobytes() == flown.states.tobytes()
    record_property("vectors", ("closed-loop steps through AXI, verilator", len(flown.commands)))


def test_bad_bus_rejected_before_build():
    with pytest.raises(ValueError, match="Unknown bus 'apb'; expected one of native, axi"):
        RTLEngine(SHAPE, "verilator", bus="apb")
