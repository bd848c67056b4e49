"""The averaging unit (hw.mppi.averager) on amaranth.sim against the golden mppi_reduce, all 32 bits
of u*, J_min, J_max, the weight sum and the finite count, and its cycle count."""

import warnings

import numpy as np
import pytest
from amaranth.hdl import UnusedElaboratable

from hw.kernel.sampling import sampled_inputs
from hw.mppi.average import mppi_reduce
from hw.mppi.averager import Averager
from hw.mppi.weights import check_weighting

H, NU, NMAX = 2, 4, 16
SIGMA = np.array([1.0, 0.02, 0.02, 0.005], np.float32)
U_MIN = np.array([0.0, -1.0, -1.0, -0.19], np.float32)
U_MAX = np.array([24.0, 1.0, 1.0, 0.19], np.float32)
SEED, BATCH = 7, 3


def _batches(rng):
    """(n, costs, weighting): N = 1, 9 with inf / NaN / equal costs (lambda), NMAX, no finite cost, and
    N = 3 after them (partials 3 .. 7 hold the earlier batches' sums and must count as +0)."""
    special = rng.uniform(10, 30, 9).astype(np.float32)
    special[[1, 4]] = [np.inf, np.nan]
    special[5] = special[2]
    return [(1, rng.uniform(10, 30, 1).astype(np.float32), "normalized"), (9, special, "lambda"),
            (NMAX, rng.uniform(10, 30, NMAX).astype(np.float32), "normalized"),
            (2, np.array([np.nan, np.inf], np.float32), "normalized"), (3, rng.uniform(10, 30, 3).astype(np.float32), "normalized")]


def test_bad_shape_refused():
    with warnings.catch_warnings(), pytest.raises(ValueError, match="horizon must be a positive integer, not 0"):
        warnings.simplefilter("ignore", UnusedElaboratable)      # the refused unit is never elaborated
        Averager(0, NU, NMAX)


def test_averager_matches_golden_mppi_reduce(record_property):
    from amaranth.sim import Simulator
    dut = Averager(H, NU, NMAX)
    rng = np.random.default_rng(1)
    batches = _batches(rng)
    nominal = rng.uniform(-0.5, 0.5, (H, NU)).astype(np.float32)
    nominal[:, 0] += 7.0
    got = []

    async def bench(ctx):
        ctx.set(dut.key[0], SEED)
        ctx.set(dut.key[1], BATCH)
        for k, v in enumerate(np.concatenate([SIGMA, U_MIN, U_MAX]).view(np.uint32)):
            ctx.set(dut.sp[k], int(v))
        for k, v in enumerate(nominal.reshape(-1).view(np.uint32)):
            ctx.set(dut.nominal[k], int(v))
        for n, costs, weighting in batches:
            for i, v in enumerate(costs.view(np.uint32)):
                ctx.set(dut.cost_we, 1)
                ctx.set(dut.cost_idx, i)
                ctx.set(dut.cost_j, int(v))
                await ctx.tick()
            ctx.set(dut.cost_we, 0)
            mode, temperature = check_weighting(weighting, 20.0, 1.0)
            ctx.set(dut.n, n)
            ctx.set(dut.mode, int(mode.view(np.uint32)))
            ctx.set(dut.temperature, int(temperature.view(np.uint32)))
            ctx.set(dut.start, 1)
            await ctx.tick()
            ctx.set(dut.start, 0)
            cycles = 1
            while not ctx.get(dut.done):
                await ctx.tick()
                cycles += 1
            u = np.array([ctx.get(dut.u_star[k]) for k in range(H * NU)], np.uint32).reshape(H, NU)
            got.append((u, ctx.get(dut.j_min), ctx.get(dut.j_max), ctx.get(dut.weight_sum), ctx.get(dut.finite), cycles))

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(bench)
    sim.run()
    for (n, costs, weighting), (u, j_min, j_max, weight_sum, finite, cycles) in zip(batches, got):
        golden = mppi_reduce(costs, sampled_inputs(SEED, BATCH, SIGMA, U_MIN, U_MAX, nominal, n), nominal,
                             weighting, 20.0, 1.0)
        assert np.array_equal(u, golden.u_star.view(np.uint32)), (n, u.view(np.float32), golden.u_star)
        assert (j_min, j_max, weight_sum, finite) == (int(golden.j_min.view(np.uint32)), int(golden.j_max.view(np.uint32)),
                                                      int(golden.weight_sum.view(np.uint32)), golden.finite), n
        assert cycles == (dut.cycles(n) if golden.finite else n + 4), (n, cycles, dut.cycles(n))
    record_property("vectors", ("amaranth.sim averaging unit (u* words)", len(batches) * H * NU))
