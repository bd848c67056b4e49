"""The array's host protocol on amaranth.sim (no Verilog build): every refusal path, each checked on
the error bits and on the costs that come back afterwards (all 32 bits against the golden model).

The whole array runs in Python, float cores included, so the shape is the smallest that still has
two pipelines and a stage that recirculates: the double integrator, P = 2, H = 2, S = 2 (K = 1),
NMAX = 4 (L = 15 cycles, a batch ~50 cycles). The tests of a shape share one simulator (compiling
it takes most of the time), reset before each test.
"""

import random
from dataclasses import replace

import numpy as np
import pytest
from amaranth.sim import Simulator

from hw.config import ArrayConfig, Fold
from hw.kernel import DoubleIntegrator, ParamLayout, tree_sum
from hw.kernel.golden import rollout_costs
from hw.rollout import ERR_BUSY, ERR_OVERFLOW, ERR_START, assemble_array
from hw.rollout.array import check_widths
from hw.rollout.loader import input_beats
from hw.dataflow import ii_bound
from hw.dataflow.modulo import UNIT_KINDS
from hw.kernel import trace_stages
from hw.dataflow.fold import FoldedDatapath
from hw.rollout.assemble import array_timing, budget_at, terminal_ii
from hw.rollout.terminal import TerminalStage

CFG = ArrayConfig(pipelines=2, horizon=2, stage_size=2, max_rollouts=4, model="double_integrator")
NMAX = CFG.max_rollouts
MODEL = DoubleIntegrator()

pytestmark = pytest.mark.xdist_group("array_protocol")      # one worker builds the simulator once


def inputs(model, cfg, n, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 1, (n, cfg.horizon, model.nu)).astype(np.float32)


def problem(model, seed):
    """x0 and p (float32) for a model: weights positive, references random."""
    rng = np.random.default_rng(100 + seed)
    x0 = rng.normal(0, 1, model.nx).astype(np.float32)
    p = rng.uniform(0.5, 2.0, model.params.size).astype(np.float32)
    return x0, p


def golden(model, x0, u, p):
    return rollout_costs(model, x0, u, p).view(np.uint32)


def bits(a):
    return [int(v) for v in np.atleast_1d(np.asarray(a, dtype=np.float32)).view(np.uint32)]


def rollout_beats(row, cfg):
    """One rollout's inputs (H, nu) as its S ``i_u`` payloads (:func:`hw.rollout.loader.input_beats`)."""
    return [int.from_bytes(beat.astype("<u4").tobytes(), "little") for beat in input_beats(row[None], cfg.stage_size)]


class Host:
    """Drives the array's host ports from an amaranth.sim testbench, one clock cycle per call of
    :meth:`cycle`; a background monitor records every ``o_cost`` transfer in :attr:`transfers`."""

    def __init__(self, ctx, built, model, cfg):
        self.ctx, self.built, self.model, self.cfg = ctx, built, model, cfg
        self.dut = built.array
        self.n_addr = self.dut.layout.n_addr
        self.transfers = []           # (index, cost bits), in transfer order
        self.ticks = 0                # clock edges since the script began (one before it: Bench._main)

    async def cycle(self, we=0, addr=0, data=0, beat=None, start=0):
        """Present these inputs for one cycle (one rising edge), then clear them."""
        ctx, dut = self.ctx, self.dut
        ctx.set(dut.cfg_we, we)
        ctx.set(dut.cfg_addr, addr)
        ctx.set(dut.cfg_data, data & 0xFFFFFFFF)
        ctx.set(dut.i_u.valid, beat is not None)
        if beat is not None:
            ctx.set(dut.i_u.payload.as_value(), beat)
        ctx.set(dut.start, start)
        await ctx.tick()
        self.ticks += 1
        for port in (dut.cfg_we, dut.i_u.valid, dut.start):
            ctx.set(port, 0)

    async def send(self, row, beats=None):
        """Send a rollout's inputs (H, nu), its S beats (or the first ``beats`` of them), each held until
        the array takes it (``i_u.ready``, read before the edge; always high)."""
        for beat in rollout_beats(row, self.cfg)[:beats]:
            while True:
                ready = self.ctx.get(self.dut.i_u.ready)
                await self.cycle(beat=beat)
                if ready:
                    break

    async def write(self, addr, value, **kw):
        await self.cycle(we=1, addr=addr, data=value, **kw)

    async def announce(self, n):
        await self.write(self.n_addr, n)

    async def registers(self, x0, p):
        for addr, value in enumerate(bits(x0) + bits(p)):
            await self.write(addr, value)

    async def load(self, x0, u, p, n=None):
        """Announce N (default len(u)), write x0 and p, send the rollouts' beats."""
        await self.announce(len(u) if n is None else n)
        await self.registers(x0, p)
        for row in u:
            await self.send(row)

    def get(self, name):
        return self.ctx.get(getattr(self.dut, name))

    async def wait_done(self, limit=400, start_high=False):
        """Cycles until ``done`` (``start`` held high meanwhile if asked); fails after ``limit``."""
        for cycles in range(1, limit):
            if self.get("done"):
                return cycles
            await self.cycle(start=int(start_high))
        raise AssertionError(f"not done {limit} cycles after start (busy {self.get('busy')}, "
                             f"{len(self.transfers)} costs)")

    async def batch(self, x0, u, p, poke=None, start_high=False):
        """Load and start a batch; ``poke(host)`` runs on the first busy cycle. Returns the batch's
        costs in rollout order (checked: each index once) and the cycles from start to done."""
        await self.load(x0, u, p)
        mark = len(self.transfers)
        await self.cycle(start=1)
        assert self.get("busy"), f"start refused, error {self.get('error'):#x}"
        if poke is not None:
            await poke(self)
        cycles = await self.wait_done(start_high=start_high)
        return self.costs(mark, len(u)), cycles

    def costs(self, mark, n):
        got = self.transfers[mark:]
        index = sorted(i for i, _ in got)
        assert index == list(range(n)), f"indices {index} for a batch of {n}"
        out = np.empty(n, dtype=np.uint32)
        for i, c in got:
            out[i] = c
        return out


class Bench:
    """One simulator of the array, reused by every test of a shape: building it (the pysim
    compilation of the float cores) costs seconds, a reset costs nothing. :meth:`run` resets the
    simulation (signals and memories to their initial values) and runs ``await script(host)``;
    a background monitor applies the back-pressure and checks the stream rules of ``o_cost``
    (valid stays up, payload unchanged, until the transfer)."""

    def __init__(self, model, cfg):
        self.model, self.cfg = model, cfg
        self.built = assemble_array(cfg, model)
        self.sim = Simulator(self.built.array)
        self.sim.add_clock(1e-8)
        self.sim.add_testbench(self._monitor, background=True)
        self.sim.add_testbench(self._main)
        self._script, self._fresh, self.host = None, True, None

    def run(self, script, ready_probability=1.0, seed=0):
        if not self._fresh:
            self.sim.reset()
        self._fresh = False
        self._script, self._ready, self._seed = script, ready_probability, seed
        self.sim.run()
        return self.host

    async def _main(self, ctx):
        self.host = Host(ctx, self.built, self.model, self.cfg)
        await ctx.tick()
        await self._script(self.host)

    async def _monitor(self, ctx):
        dut = self.built.array
        rng = random.Random(self._seed)
        held = None                                     # payload offered and not yet taken
        while True:
            ready = self._ready >= 1.0 or rng.random() < self._ready
            ctx.set(dut.o_cost.ready, ready)
            valid, word = ctx.get(dut.o_cost.valid), ctx.get(dut.o_cost.payload.as_value())
            if held is not None:
                assert valid and word == held, "o_cost dropped or changed a beat before its transfer"
            held = word if valid and not ready else None
            if valid and ready and self.host is not None:
                self.host.transfers.append((word & 0xFFFF, word >> 16))
            await ctx.tick()


@pytest.fixture(scope="module")
def bench():
    return Bench(MODEL, CFG)


def check(costs, model, x0, u, p):
    want = golden(model, x0, u, p)
    bad = np.nonzero(costs != want)[0]
    assert len(bad) == 0, f"{len(bad)} of {len(u)} costs differ, first {bad[0]}: {costs[bad[0]]:#010x} vs {want[bad[0]]:#010x}"


# -- batches that should just work -----------------------------------------------------------------

def test_batch_sizes_and_cycles(bench):
    """N = 1, 3, NMAX in a row (no state leaks), each within the static schedule's bound."""
    async def script(host):
        for n, seed in ((1, 1), (NMAX, 2), (3, 3)):
            x0, p = problem(MODEL, seed)
            u = inputs(MODEL, CFG, n, seed)
            costs, cycles = await host.batch(x0, u, p)
            check(costs, MODEL, x0, u, p)
            assert host.get("error") == 0 and not host.get("busy")
            bound = design_cycles(host.built, n)
            assert cycles <= bound, f"N = {n}: {cycles} cycles, bound {bound}"
    bench.run(script)


def design_cycles(built, n):
    """The cycle bound from start to done for N = n: the static schedule to the last FIFO write, then
    one cost per cycle out and 4 cycles of FIFO, output register and done (as tests/test_array.py)."""
    return built.batch_cycles(n) + n + 4


def test_back_pressure(bench):
    """ready 30 % of cycles: every cost once, bit-exact, stream rules held (checked by the monitor)."""
    x0, p = problem(MODEL, 4)
    u = inputs(MODEL, CFG, NMAX, 4)
    seen = {}

    async def script(host):
        costs, seen["cycles"] = await host.batch(x0, u, p)
        check(costs, MODEL, x0, u, p)
        assert host.get("error") == 0
    bench.run(script, ready_probability=0.3, seed=7)
    assert seen["cycles"] > design_cycles(bench.built, NMAX)          # the host really held it back


# -- refusals --------------------------------------------------------------------------------------

def test_start_before_all_inputs(bench):
    x0, p = problem(MODEL, 5)
    u = inputs(MODEL, CFG, 3, 5)

    async def script(host):
        await host.announce(3)
        await host.registers(x0, p)
        for row in u[:2]:
            await host.send(row)
        await host.cycle(start=1)                      # 2 of 3 loaded: refused
        await host.cycle()
        assert host.get("error") == ERR_START and not host.get("busy") and not host.transfers
        await host.send(u[2])
        mark = len(host.transfers)
        await host.cycle(start=1)
        assert host.get("busy")
        await host.wait_done()
        check(host.costs(mark, 3), MODEL, x0, u, p)
        assert host.get("error") == ERR_START          # sticky until N is written
    bench.run(script)


def test_start_while_busy(bench):
    x0, p = problem(MODEL, 6)
    u = inputs(MODEL, CFG, NMAX, 6)

    async def script(host):
        async def poke(host):
            await host.cycle(start=1)
        costs, _ = await host.batch(x0, u, p, poke=poke)
        check(costs, MODEL, x0, u, p)
        assert host.get("error") == ERR_START
    bench.run(script)


def test_start_held_high(bench):
    """start high from the accepted cycle until well after done: one batch, each cost once."""
    x0, p = problem(MODEL, 7)
    u = inputs(MODEL, CFG, NMAX, 7)

    async def script(host):
        costs, _ = await host.batch(x0, u, p, start_high=True)
        check(costs, MODEL, x0, u, p)
        for _ in range(40):                             # inputs consumed: start stays refused
            await host.cycle(start=1)
            assert not host.get("busy")
        assert len(host.transfers) == NMAX and host.get("error") == ERR_START
    bench.run(script)


@pytest.mark.parametrize("n", [0, NMAX + 1, 2 ** 17 + 2, 2 ** 32 - 1])
def test_invalid_n_refused(bench, n):
    """N = 0 or > NMAX (all 32 bits compared, 2**17 + 2 is 2 in a narrower register): beats
    overflow, start is refused; the next valid batch is golden with the errors cleared."""
    x0, p = problem(MODEL, 8)
    u = inputs(MODEL, CFG, 2, 8)

    async def script(host):
        await host.announce(n)
        await host.registers(x0, p)
        for row in u:
            await host.send(row)
        await host.cycle(start=1)
        for _ in range(3):
            await host.cycle()
        assert not host.get("busy") and not host.transfers
        assert host.get("error") == ERR_START | ERR_OVERFLOW
        costs, _ = await host.batch(x0, u, p)
        check(costs, MODEL, x0, u, p)
        assert host.get("error") == 0
    bench.run(script)


def test_extra_inputs_dropped(bench):
    """Beats beyond N: dropped and flagged; the costs are those of the first N."""
    x0, p = problem(MODEL, 9)
    u = inputs(MODEL, CFG, 3, 9)

    async def script(host):
        await host.load(x0, u, p)
        await host.send(np.ones_like(u[0]))
        assert host.get("error") == ERR_OVERFLOW
        mark = len(host.transfers)
        await host.cycle(start=1)
        await host.wait_done()
        check(host.costs(mark, 3), MODEL, x0, u, p)
        assert host.get("error") == ERR_OVERFLOW
    bench.run(script)


def test_beat_with_the_n_write_dropped_and_flagged(bench):
    """A beat in the cycle N is written (which rewinds the input count) is dropped and flagged
    (ERR_OVERFLOW), not written where nothing counts it; the batch loaded after it is golden."""
    x0, p = problem(MODEL, 12)
    u = inputs(MODEL, CFG, 2, 12)

    async def script(host):
        await host.announce(len(u))                       # room for beats: the rewind is what drops it
        await host.cycle(we=1, addr=host.n_addr, data=len(u), beat=rollout_beats(u[0], CFG)[0])
        assert host.get("error") == ERR_OVERFLOW
        await host.registers(x0, p)
        for row in u:
            await host.send(row)
        mark = len(host.transfers)
        await host.cycle(start=1)
        await host.wait_done()
        check(host.costs(mark, len(u)), MODEL, x0, u, p)
        assert host.get("error") == ERR_OVERFLOW              # sticky until N is written again
    bench.run(script)


def test_cost_dropped_at_a_full_fifo_is_flagged(monkeypatch):
    """Costs cannot be lost in silence: with a pipeline FIFO of one entry (the array builds R + 1) and
    the host not taking costs, the costs that find it full set ERR_LOST (and the batch, short of
    its costs, stays busy: the engines raise on the flag, naming it)."""
    import hw.rollout.assemble as assemble_module
    from hw.rollout import ERR_LOST, error_names
    from hw.rollout.pipeline import Pipeline

    class OneEntryFifo(Pipeline):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self._fifo_depth = 1
    monkeypatch.setattr(assemble_module, "Pipeline", OneEntryFifo)
    small = Bench(MODEL, CFG)
    x0, p = problem(MODEL, 13)
    u = inputs(MODEL, CFG, NMAX, 13)
    seen = {}

    async def script(host):
        await host.load(x0, u, p)
        await host.cycle(start=1)
        assert host.get("busy")
        for _ in range(300):
            await host.cycle()
        seen["error"], seen["busy"] = host.get("error"), host.get("busy")
    small.run(script, ready_probability=1e-9)
    assert seen["error"] == ERR_LOST and seen["busy"], error_names(seen["error"])
    assert error_names(ERR_LOST | ERR_OVERFLOW) == "ERR_OVERFLOW, ERR_LOST"


def test_cost_of_a_rollout_past_n_is_flagged(monkeypatch):
    """A cost whose rollout index is not below N sets ERR_INDEX: an arbiter that numbers its P = 2
    pipelines as if there were 3 gives rollout (local 1, pipeline 1) the index 1 * 3 + 1 = 4 = N."""
    import hw.rollout.array as array_module
    from hw.rollout import ERR_INDEX, error_names
    from hw.rollout.arbiter import CostArbiter

    class MisnumberingArbiter(CostArbiter):
        def __init__(self, pipelines, *args):
            super().__init__(pipelines, *args)
            self.pipelines = pipelines + 1
    monkeypatch.setattr(array_module, "CostArbiter", MisnumberingArbiter)
    small = Bench(MODEL, CFG)
    x0, p = problem(MODEL, 14)
    u = inputs(MODEL, CFG, NMAX, 14)
    seen = {}

    async def script(host):
        await host.load(x0, u, p)
        await host.cycle(start=1)
        await host.wait_done()
        seen["error"], seen["indices"] = host.get("error"), sorted(i for i, _ in host.transfers)
        await host.announce(NMAX)
        seen["cleared"] = host.get("error")
    small.run(script)
    assert seen["error"] == ERR_INDEX, error_names(seen["error"])
    assert seen["indices"] == [0, 1, 3, 4] and seen["cleared"] == 0


def test_input_beats_layout():
    """Beat i * S + s, word k * nu + c is u[i, k * S + s, c] (built here by loops); with S = 1 or
    K = 1 the beats, concatenated, are u's words in order; a horizon S does not divide is named."""
    u = np.arange(1, 2 * 6 * 3 + 1, dtype=np.float32).reshape(2, 6, 3)      # N = 2, H = 6, nu = 3
    words = u.view(np.uint32)
    expect = np.zeros((2 * 3, 2 * 3), dtype=np.uint32)                       # S = 3, K = 2
    for i in range(2):
        for s in range(3):
            for k in range(2):
                for c in range(3):
                    expect[i * 3 + s, k * 3 + c] = words[i, k * 3 + s, c]
    beats = input_beats(u, 3)
    assert beats.dtype == np.uint32 and beats.shape == expect.shape and (beats == expect).all()
    for stage_size in (1, 6):
        assert input_beats(u, stage_size).tobytes() == words.tobytes()
    with pytest.raises(ValueError, match=r"\(2, 6, 3\).*S = 4"):
        input_beats(u, 4)


def test_reannounce_mid_load(bench):
    """Writing N again rewinds the loader: the beats before it are forgotten, a rollout cut short
    among them (its first of S = 2 beats: the next rollout's first beat is its iteration 0 again)."""
    x0, p = problem(MODEL, 10)
    u = inputs(MODEL, CFG, 3, 10)
    junk = inputs(MODEL, CFG, 2, 11) * 7

    async def script(host):
        await host.announce(3)
        for row in junk:
            await host.send(row)
        await host.send(junk[0], beats=1)
        costs, _ = await host.batch(x0, u, p)          # announces 3 again, then loads u
        check(costs, MODEL, x0, u, p)
        assert host.get("error") == 0
    bench.run(script)


def test_announce_in_start_cycle_refused(bench):
    """N written in the very cycle of start: the start is refused (the inputs were for the old N)."""
    x0, p = problem(MODEL, 12)
    u = inputs(MODEL, CFG, NMAX, 12)

    async def script(host):
        await host.load(x0, u[:2], p)
        await host.write(host.n_addr, NMAX, start=1)
        await host.cycle()
        assert not host.get("busy") and host.get("error") == ERR_START
        costs, _ = await host.batch(x0, u, p)
        check(costs, MODEL, x0, u, p)
    bench.run(script)


def _poke_x0(host):
    return host.write(0, bits(np.float32(1e3))[0])


def _poke_p(host):
    return host.write(host.model.nx, bits(np.float32(-3.0))[0])


async def _poke_n(host):
    await host.announce(1)              # taken, it would end the batch after one cost ...
    await _poke_beat(host)              # ... or, rewinding the loader, let this beat overwrite rollout 0


def _poke_beat(host):
    return host.cycle(beat=rollout_beats(np.full((CFG.horizon, MODEL.nu), 5.0, dtype=np.float32), CFG)[0])


@pytest.mark.parametrize("poke", [_poke_x0, _poke_p, _poke_n, _poke_beat], ids=["x0", "p", "N", "beat"])
def test_writes_while_busy_ignored(bench, poke):
    """On the first busy cycle, a write of x0[0], p[0] or N (then a beat), or an input beat: each
    would change the costs if taken (rollouts 2, 3 enter stage 0 on the next cycle; rollout 0
    reads its bank again for its second iteration 15 cycles later). Ignored, flagged ERR_BUSY
    alone, costs golden."""
    x0, p = problem(MODEL, 13)
    u = inputs(MODEL, CFG, NMAX, 13)

    async def script(host):
        costs, _ = await host.batch(x0, u, p, poke=poke)
        check(costs, MODEL, x0, u, p)
        assert host.get("error") == ERR_BUSY
    bench.run(script)


# -- parameter settling ----------------------------------------------------------------------------

class GainIntegrator(DoubleIntegrator):
    """The double integrator with an input gain k = ((g0 g1) g2) g3 computed from parameters alone:
    three chained float multiplies (6 cycles at the default latency) that must settle after p is
    written, and k * a is the first operation of the velocity update."""

    name = "gain_integrator"
    params = ParamLayout(DoubleIntegrator.params.fields + (("gain", 4),))

    def step(self, x, u, p):
        px, py, vx, vy = x
        ax, ay = u
        q = self.params.split(p)
        g = q["gain"]
        k = ((g[0] * g[1]) * g[2]) * g[3]
        x_next = [px + self.dt * vx, py + self.dt * vy, vx + k * ax, vy + k * ay]
        cost = tree_sum([w * ((v - r) * (v - r)) for v, r, w in zip(x, q["x_ref"], q["w_x"])])
        return x_next, cost


def test_start_waits_for_parameters_to_settle():
    """g0 written in the cycle of start ("late"): the schedule waits ``settle_cycles`` and the costs
    are golden (without the wait k is stale for the first rollouts); written 20 cycles before
    ("early"), nothing waits."""
    model = GainIntegrator()
    cfg = ArrayConfig(pipelines=1, horizon=1, stage_size=1, max_rollouts=2, model="double_integrator")
    u = inputs(model, cfg, 2, 14)
    x0, p = problem(model, 14)
    g0 = model.nx + model.params.offset("gain")
    stale = p.copy()
    stale[g0 - model.nx] = 3.0
    seen = {}

    async def script(host):
        for name in ("late", "early"):
            await host.load(x0, u, stale)
            mark = len(host.transfers)
            if name == "late":
                await host.write(g0, bits(p)[g0 - model.nx], start=1)
            else:
                await host.write(g0, bits(p)[g0 - model.nx])
                for _ in range(20):
                    await host.cycle()
                await host.cycle(start=1)
            assert host.get("busy")
            seen[name] = await host.wait_done()
            check(host.costs(mark, 2), model, x0, u, p)
            assert host.get("error") == 0
    bench = Bench(model, cfg)
    bench.run(script)
    built = bench.built
    assert built.settle_cycles == 6
    assert seen["late"] == seen["early"] + built.settle_cycles


# -- folded arrays -------------------------------------------------------------------------------

# The protocol shape, folded on 4 addsub and 4 mul units: II = 6 (22 addsub ops / 4), a stage loop of
# L = 84 cycles (latency 80 at the cores' maximum latencies, padded to a multiple of 6) holding 14
# slots, so NMAX = 6 rollouts fill part of one group of each pipeline.
FOLDED = ArrayConfig(pipelines=2, horizon=2, stage_size=2, max_rollouts=6, model="double_integrator",
                     fold=Fold(addsub=4, mul=4, cmp=0))


# 5 + 4 units: II = 5 and a datapath latency of 74, so the loop L = 75 needs no padding at all.
FOLDED_UNPADDED = ArrayConfig(pipelines=2, horizon=2, stage_size=2, max_rollouts=6, model="double_integrator",
                              fold=Fold(addsub=5, mul=4, cmp=0))


@pytest.fixture(scope="module")
def folded_bench():
    return Bench(MODEL, FOLDED)


async def timed_batch(host, x0, u, p, idle=0, limit=2000):
    """Load a batch, wait ``idle`` cycles, start it; returns its costs (rollout order), the alignment
    wait the schedule predicts for this start (the datapaths' phase counts from reset: cycle c has
    phase c mod ii) and the cycles from start to the last cost leaving a terminal stage (into its FIFO)."""
    await host.load(x0, u, p)
    for _ in range(idle):
        await host.cycle()
    mark = len(host.transfers)
    start_cycle = host.ticks + 1                      # cycles since reset (Bench._main ticks once first)
    await host.cycle(start=1)
    assert host.get("busy"), f"start refused, error {host.get('error'):#x}"
    terminal_valid = [pipe._terminal.o_cost.valid for pipe in host.dut._pipes]
    last = None
    for k in range(1, limit):
        if any(host.ctx.get(v) for v in terminal_valid):
            last = k
        if host.get("done"):
            break
        await host.cycle()
    else:
        raise AssertionError(f"not done {limit} cycles after start")
    align = host.built.timing.align
    return host.costs(mark, len(u)), (align - 1 - (start_cycle + 1)) % align, last


def resource_bound(graph, budget):
    """The fewest cycles per input set on ``budget`` (kind -> units): per kind, its ops over its units,
    rounded up (the kinds: add and sub share addsub units; mul; the compares share cmp units)."""
    counts, kinds = graph.op_counts(), {"addsub": ("add", "sub"), "mul": ("mul",), "cmp": ("lt", "le", "eq")}
    return max(-(-sum(counts.get(op, 0) for op in kinds[kind]) // units)
               for kind, units in budget.items() if units)


def check_schedule_cycles(bench, cfg, cases):
    """For each ``(n, idle)``: costs golden, and the cycles to the last cost exactly
    :meth:`hw.rollout.timing.ArrayTiming.batch_cycles` at the predicted wait."""
    seen = []

    async def script(host):
        for n, idle in cases:
            x0, p = problem(MODEL, n + idle)
            u = inputs(MODEL, cfg, n, n + idle)
            costs, wait, last = await timed_batch(host, x0, u, p, idle)
            check(costs, MODEL, x0, u, p)
            assert host.get("error") == 0
            seen.append((n, wait, last))
    bench.run(script)
    timing = bench.built.timing
    for n, wait, last in seen:
        assert last == timing.batch_cycles(n, wait), f"N = {n}, wait {wait}: {last} cycles, formula " \
                                                      f"{timing.batch_cycles(n, wait)}"
    return seen


def test_schedule_cycles_formula_spatial(bench):
    """The spatial schedule: the cycle of the last cost is the formula's, N = 1, 3, NMAX."""
    seen = check_schedule_cycles(bench, CFG, [(1, 0), (3, 0), (NMAX, 0)])
    assert {wait for _, wait, _ in seen} == {0}
    assert array_timing(CFG) == bench.built.timing            # the figures without building the array


def test_folded_schedule_cycles_formula(folded_bench):
    """Folded: starts on different phases (idle cycles before start) wait 0 .. align - 1 cycles for
    the datapaths' phases, and the last cost comes exactly when the formula says, for N = 1, 5, NMAX.
    The terminal is the slower one (II 12 on one unit per kind, behind its FIFO): a pipeline's 3
    rollouts leave the stage 6 cycles apart and queue."""
    built = folded_bench.built
    rollout, terminal = trace_stages(MODEL)
    assert built.ii == max(resource_bound(g, FOLDED.fold.budget) for g in (rollout, terminal))
    one_each = resource_bound(terminal, dict.fromkeys(FOLDED.fold.budget, 1))
    assert built.terminal_ii == built.timing.align == built.ii * -(-one_each // built.ii) > built.ii
    assert built.timing.slots > 1                                  # rollouts interleave in the stage loop
    assert array_timing(FOLDED) == built.timing              # the figures without building the array
    seen = check_schedule_cycles(folded_bench, FOLDED, [(1, 0), (5, 1), (FOLDED.max_rollouts, 3), (2, 2)])
    assert len({wait for _, wait, _ in seen}) >= 3


@pytest.mark.filterwarnings("ignore::amaranth.hdl.UnusedElaboratable")   # the refused TerminalStage
def test_terminal_ii():
    """The terminal's II behind folded stages: the smallest multiple of the stages' II at which one
    unit per kind does (the quadrotor's terminal needs 40 addsub ops: 51 = 3 x 17 at (5, 5, 1)),
    never more than S times it, and the stages' II itself when S = 1 or spatial."""
    _, terminal = trace_stages(ArrayConfig().build_model())
    assert ii_bound(terminal, dict.fromkeys(UNIT_KINDS, 1)) == 40
    assert [terminal_ii(ii, 25, terminal) for ii in (1, 17, 21, 40, 81)] == [1, 51, 42, 40, 81]
    assert terminal_ii(17, 2, terminal) == 34 and terminal_ii(17, 1, terminal) == 17
    assert array_timing(ArrayConfig(horizon=25, stage_size=25, fold=Fold(addsub=5, mul=5, cmp=1))).terminal_ii == 51
    with pytest.raises(ValueError, match="terminal II 10 must be a multiple of the stages' 4"):
        TerminalStage(None, 10, 2, 1, 4, ii=10, up_ii=4)


def test_folded_terminal_reads_its_own_copy_of_p():
    """A folded terminal's datapath reads p from registers of the terminal's: a new p reaches the
    datapath's port one clock edge later, all 32 bits of every word (double integrator, II 12)."""
    _, graph = trace_stages(MODEL)
    dp = FoldedDatapath(graph, budget_at(Fold(1, 1, 1).budget, graph, 12), ii=12)
    stage = TerminalStage(dp, dp.latency, MODEL.nx, MODEL.params.size, 2, ii=12)
    words = [np.uint32(0x3F800000 + 0x1111 * k) for k in range(MODEL.params.size)]
    new = int.from_bytes(np.array(words, dtype="<u4").tobytes(), "little")
    sim = Simulator(stage)
    sim.add_clock(1e-6)

    async def bench(ctx):
        await ctx.tick()
        ctx.set(stage.p.as_value(), new)
        assert ctx.get(dp.p.as_value()) == 0                     # before the edge: the old copy
        await ctx.tick()
        assert ctx.get(dp.p.as_value()) == new
    sim.add_testbench(bench)
    sim.run()


def test_folded_unpadded_loop_schedule_cycles():
    """A folded stage whose loop needs no padding (L = latency + 1 is a multiple of II = 5): golden,
    and the cycles the formula's, for starts on different phases."""
    bench = Bench(MODEL, FOLDED_UNPADDED)
    built = bench.built
    assert built.ii > 1 and (built.rollout_latency + 1) % built.ii == 0 and built.loop_cycles == built.rollout_latency + 1
    seen = check_schedule_cycles(bench, FOLDED_UNPADDED, [(6, 0), (3, 1)])
    assert len({wait for _, wait, _ in seen}) >= 2


def test_folded_back_pressure_and_refusals(folded_bench):
    """A folded array under the same protocol: back-pressure (ready 30 %), a start while busy and a
    write while busy refused; consecutive batches golden."""
    x0, p = problem(MODEL, 20)
    u = inputs(MODEL, FOLDED, FOLDED.max_rollouts, 20)

    async def script(host):
        async def poke(host):
            await host.cycle(start=1)
            await _poke_x0(host)
        costs, _ = await host.batch(x0, u, p, poke=poke)
        check(costs, MODEL, x0, u, p)
        assert host.get("error") == ERR_START | ERR_BUSY
        costs, _ = await host.batch(-x0, u[:3], p)
        check(costs, MODEL, -x0, u[:3], p)
    folded_bench.run(script, ready_probability=0.3, seed=3)


# -- widths ---------------------------------------------------------------------------------------

def test_index_width_checked():
    """NMAX beyond the 16-bit index of o_cost: refused before any datapath is built."""
    cfg = ArrayConfig(pipelines=3, horizon=2, stage_size=1, max_rollouts=2 ** 16 + 1, model="double_integrator")
    message = r"max_rollouts 65537 \(on 3 pipelines\).*16-bit index field of o_cost holds 0 \.\. 65535"
    with pytest.raises(ValueError, match=message):
        assemble_array(cfg, MODEL)
    check_widths(ArrayConfig(pipelines=3, max_rollouts=2 ** 16), 13, 54)          # the largest that fits


def test_address_width_checked():
    """More registers than the 8-bit cfg_addr reaches: refused (RolloutArray runs the same check)."""
    message = r"257 registers \(x0: 13, p: 243, N: 1\).*8-bit cfg_addr, which addresses 256"
    with pytest.raises(ValueError, match=message):
        check_widths(CFG, 13, 243)
    check_widths(CFG, 13, 242)


def test_bank_lanes_one_block_ram_wide():
    """The input bank's memories: each as wide as an 18-kbit block RAM's port at the bank's depth,
    together every bit once, in order (the arrays above read them back bit-exact through it)."""
    from hw.rollout.stage import BLOCK_RAM_WIDTHS, bank_lanes
    assert bank_lanes(128, 8192) == [(lo, 2) for lo in range(0, 128, 2)]          # P1 H25 S25 N256: 64 x 8192 x 2
    assert bank_lanes(128, 32) == [(0, 36), (36, 36), (72, 36), (108, 20)]
    assert bank_lanes(8, 1 << 15) == [(k, 1) for k in range(8)]                     # deeper than one block RAM
    for depth in (1, 100, 512, 513, 2048, 3000, 16384):
        lanes = bank_lanes(100, depth)
        assert [lo for lo, _ in lanes] == [sum(w for _, w in lanes[:k]) for k in range(len(lanes))]
        assert sum(w for _, w in lanes) == 100
        fit = min(d for d in BLOCK_RAM_WIDTHS if d >= depth)
        assert max(w for _, w in lanes) == BLOCK_RAM_WIDTHS[fit]


QUAD = dict(pipelines=1, horizon=4, stage_size=2, max_rollouts=16)


@pytest.mark.parametrize("fold", [None, Fold(addsub=4, mul=4, cmp=1)], ids=["spatial", "folded"])
@pytest.mark.parametrize("sampling, averaging", [("host", "host"), ("onchip", "host"), ("onchip", "onchip")])
def test_array_timing_is_the_built_arrays(fold, sampling, averaging):
    """:func:`hw.rollout.assemble.array_timing` (schedules only, nothing built) gives the timing of the
    array :func:`assemble_array` builds, for every kind of array: spatial or folded, host or on-chip
    sampling (whose rollout datapath holds the sampler), host or on-chip averaging. The built array's
    timing is checked against simulation by the schedule tests above and, on chip, by
    tests/test_onchip_averaging.py."""
    cfg = ArrayConfig(**QUAD, fold=fold, sampling=sampling, averaging=averaging)
    built = assemble_array(cfg, cfg.build_model())
    assert array_timing(cfg) == built.timing
    if sampling == "onchip":            # the sampler is part of the rollout datapath's schedule
        assert built.timing.rollout_latency != array_timing(replace(cfg, sampling="host", averaging="host")).rollout_latency


@pytest.mark.filterwarnings("ignore::amaranth.hdl.UnusedElaboratable")   # the refused stages' datapaths
def test_a_stage_refuses_a_datapath_of_another_phase():
    """The phase a datapath takes input sets on is part of its signature, black boxes included: a stage
    or terminal that counts another phase is refused when built, not found out in simulation."""
    from hw.dataflow import Datapath
    from hw.emit import ModuleLibrary
    from hw.rollout.stage import RolloutStage
    rollout, terminal = trace_stages(MODEL)
    folded = FoldedDatapath(rollout, budget_at(Fold(1, 1, 1).budget, rollout, 24), ii=24)
    box = ModuleLibrary().instance("di_rollout_fold", lambda: folded)
    assert folded.signature.ii == box.signature.ii == 24
    for dp in (folded, box):
        with pytest.raises(ValueError, match="rollout stage counts its phase modulo 12, but its datapath takes "
                                             "input sets every 24 cycles"):
            RolloutStage(dp, folded.latency, MODEL.nx, MODEL.nu, MODEL.params.size, 2, 2, ii=12)
    spatial = Datapath(terminal)
    assert spatial.signature.ii == 1
    with pytest.raises(ValueError, match="terminal stage counts its phase modulo 2, but its datapath takes input "
                                         "sets every 1 cycles"):
        TerminalStage(spatial, spatial.latency, MODEL.nx, MODEL.params.size, 2, ii=2)
