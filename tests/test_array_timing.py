"""The timing figures of every kind of array against a simulation of that same array (amaranth.sim).

``array_timing(cfg)`` (schedules only, what ``implement`` and ``synth`` report) must be the cycles the
built array takes: spatial or folded, host or on-chip sampling (the sampler is part of the rollout
datapath), host or on-chip averaging. Host-sampled arrays are timed cost by cost in
tests/test_array_protocol.py (``test_schedule_cycles_formula_*``), and ``mppi_cycles`` of a spatial
and a folded averaging array on Verilator in tests/test_onchip_averaging.py; here the on-chip
sampling arrays, spatial and folded, and a folded one with averaging (the unit changes nothing
before the last cost, and a spatial unit costs 30 s of amaranth.sim more than it checks), on the
double integrator, P = 2, H = 2, S = 2, NMAX = 4: the cycle the last cost leaves a terminal
stage is :meth:`~hw.rollout.timing.ArrayTiming.batch_cycles` at the alignment wait the phase
predicts (less the settling wait the figure allows for, as the parameters have settled), and with on-chip averaging ``done`` rises exactly at the drain, the unit's passes
(:meth:`hw.mppi.averager.Averager.cycles`) and the result words later.
"""

import numpy as np
import pytest

from hw.config import ArrayConfig, Fold
from hw.kernel.sampling import sampling_register_names
from hw.mppi.weights import check_weighting
from hw.rollout.assemble import array_timing
from hw.synth.implement import iteration_figures
from test_array_protocol import MODEL, Bench, bits, problem, rollout_beats

FOLD = Fold(addsub=4, mul=4, cmp=1)
KINDS = [(None, "host"), (FOLD, "host"), (FOLD, "onchip")]


def sampling_words(nu, seed):
    """seed, batch (uint32), sigma, u_min, u_max (float32 bits) in register order."""
    floats = {"sigma": 0.5, "u_min": -2.0, "u_max": 2.0}
    names = sampling_register_names(nu)
    return [seed, 3] + [bits(floats[name.split("[")[0]])[0] for name in names[2:]]


@pytest.mark.parametrize("fold, averaging", KINDS, ids=[f"{'folded' if f else 'spatial'}-{a}-averaging"
                                                        for f, a in KINDS])
def test_onchip_timing_is_the_simulated_arrays(fold, averaging):
    cfg = ArrayConfig(pipelines=2, horizon=2, stage_size=2, max_rollouts=4, model="double_integrator",
                      sampling="onchip", averaging=averaging, fold=fold)
    bench = Bench(MODEL, cfg)
    timing, layout, averager = array_timing(cfg), bench.built.layout, bench.built.averager
    assert timing == bench.built.timing
    mode, temperature = check_weighting("normalized", 20.0, 1.0)
    seen = []

    async def script(host):
        for n in (1, 3, 4):
            x0, p = problem(MODEL, n)
            nominal = np.full((cfg.horizon, MODEL.nu), 0.25, dtype=np.float32)
            await host.announce(n)
            await host.registers(x0, p)
            for k, word in enumerate(sampling_words(MODEL.nu, n)):
                await host.write(layout.sampling_addr + k, word)
            if averaging == "onchip":
                for k, word in enumerate([1, *bits([mode, temperature])]):
                    await host.write(layout.averaging_addr + k, word)
            for beat in rollout_beats(nominal, cfg):
                await host.cycle(beat=beat)
            while (host.ticks + 2) % timing.align:        # start where the phase makes it wait longest
                await host.cycle()
            mark, start = len(host.transfers), host.ticks + 1
            await host.cycle(start=1)
            assert host.get("busy"), f"start refused, error {host.get('error'):#x}"
            terminals = [pipe._terminal.o_cost.valid for pipe in host.dut._pipes]
            last = None
            for k in range(1, 3000):
                if any(host.ctx.get(v) for v in terminals):
                    last = k
                if host.get("done"):
                    break
                await host.cycle()
            assert host.get("error") == 0
            got = [i for i, _ in host.transfers[mark:]]
            assert sorted(got) == list(range(layout.output_words(n, averaging == "onchip")))
            costs = None if averaging == "host" else [c for _, c in host.transfers[mark:]]
            seen.append((n, (timing.align - 1 - (start + 1)) % timing.align, last, k, costs))
    bench.run(script)
    settled = timing.settle_cycles            # the figures' most; the S beats after the last write let them settle
    assert cfg.stage_size >= settled
    for n, wait, last, done, words in seen:
        assert wait == timing.align - 1
        assert last == iteration_figures(cfg, None, n)[f"cycles_per_batch_n{n}"] - settled, (n, last)
        if averaging == "onchip":
            assert words[layout.result_word("finite")] == n            # every cost finite: the unit's full passes
            assert done == timing.drain_cycles(n) - settled + averager.cycles(n) + layout.result_words + 1, (n, done)
            assert done == bench.built.mppi_cycles(n).total - settled + 1
