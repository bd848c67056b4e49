"""The AXI top (hw/bus) under cocotbext-axi: registers, every bus error, back-pressure on both
streams, irq, TLAST checking, soft reset mid-batch, and costs bit-exact (uint32) against the golden
model, on Verilator and Icarus. The cocotb side is :mod:`sim.axi_tb`."""

import json
import time

import numpy as np
import pytest

from host.engines import GoldenEngine
from hw.bus import RegisterMap
from hw.config import ArrayConfig
from hw.rollout import build_array
from sim.runner import BUILD_ROOT, build, run_test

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
            "u": u.reshape(n, -1).astype("<f4").tobytes().hex(), "golden": golden.tolist()}


@pytest.fixture(scope="module")
def design():
    return build_array(SHAPE)


@pytest.mark.parametrize("simulator", ["verilator", "icarus"])
def test_axi_top_with_cocotbext_axi(design, simulator, tmp_path, record_property):
    model = SHAPE.build_model()
    batches = [make_batch(SHAPE, model, n, seed) for seed, n in enumerate((SHAPE.max_rollouts, 3, 1, 5))]
    spec = {"regmap": design.regmap.to_dict(), "beat_bytes": 4 * SHAPE.horizon * model.nu, "nmax": SHAPE.max_rollouts,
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


def test_register_map_outputs():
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
    with pytest.raises(ValueError, match="params of 1000 words do not fit the 896-word params window"):
        RegisterMap(SHAPE, 4, 2, 1000)
