"""The averaging unit beside the rollout array: costs in, u* out (one lane, the golden model's order).

It holds a batch's costs in an on-chip buffer and computes :func:`hw.mppi.average.mppi_reduce` of
them bit for bit, regenerating every sampled input U_i[t] with the on-chip sampler instead of
storing it. Its three float datapaths are compiled from the same DSL functions the golden model
runs: the weight (:func:`hw.mppi.weights.weight_fn`), the sampled input
(:func:`hw.kernel.sampling.sampled_input`) and the finish (:func:`hw.mppi.average.finish_fn`).

Passes after ``start`` (cycles at the default core latencies; N = ``n``, H = horizon)
--------------------------------------------------------------------------------------
1. **extrema** (N + 2): read the buffer i = 0 .. N-1; running J_min / J_max over the finite costs
   with two combinational compares (a cost replaces the minimum only when strictly below it: the
   first of equal values stays, as :func:`~hw.mppi.weights.cost_extrema`), and the finite count.
   No finite cost: u* = the nominal, done (N + 4 cycles in all).
2. **weights** (weight settle + N + weight latency + add latency + 5): the weight datapath's static
   inputs are [J_min, J_max, mode, temperature]; after its settle (the span's reciprocal) the costs
   stream through it, one per cycle; w_i goes to a weight buffer and into weight-sum partial i mod 8.
3. **accumulate** (sampler settle + N H + sampler latency + mul and add latencies + 4): for
   i = 0 .. N-1 (outer), t = 0 .. H-1 (inner) the sampler draws U_i[t] (nu channels), and
   w_i U_i[t, c] is added to partial (i mod 8, t, c), held in eight memories of H words (read, add,
   write back; the same partial comes back 8 H cycles later, so any add latency below 8 H - 1
   works; partials of i < 8 start at +0).
4. **finish** (finish settle + H + finish latency + 3, then one cycle to raise ``done``): the weight
   sum's partials are static inputs of the finish datapath (tree sum, reciprocal); the eight
   partials of each t stream through it and u*[t] lands in the output registers. A partial that no
   rollout reached (q >= N, a batch of fewer than 8) enters as +0, as in the golden model, not as
   what the memory holds from an earlier batch.

:meth:`Averager.cycles` gives the total: at the default latencies 5,652 cycles for N = 200, H = 25
(the accumulate pass alone is N H = 5,000: one lane draws one U_i[t] per cycle). The way to the
rollout array's pace (747 cycles a batch at (P, H, S) = (1, 25, 1)) is more lanes: L lanes, each
with its own sampler, four multipliers and four adders and serving steps t = l, l + L, ..., take
N H / L cycles in the same order (the partials stay where they are), so the bits do not change.

Ports: the cost buffer's write port (``cost_we``, ``cost_idx``, ``cost_j``), the batch registers
(``n``, ``mode``, ``temperature`` as in :func:`~hw.mppi.weights.check_weighting`, ``key`` =
(seed, batch), ``sp`` = sigma, u_min, u_max, ``nominal`` = H x nu words, t-major), ``start`` (one
cycle, while idle), ``busy``, ``done`` (sticky until the next start), and the results ``u_star``
(H x nu words), ``j_min``, ``j_max``, ``weight_sum`` (float32 bits) and ``finite``.
"""

from amaranth.hdl import Const, Module, Mux, Signal
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from hw.dataflow import Datapath, trace
from hw.fp import make_core
from hw.kernel.sampling import sampled_input

from .average import ACC_INTERLEAVE, finish_fn
from .weights import WEIGHT_INPUTS, weight_fn

__all__ = ["Averager", "sampler_fn"]

_POS_INF, _NEG_INF = 0x7F800000, 0xFF800000


def sampler_fn(key, ctr, nominal, sp):
    """The sampled input ``u`` = U_i[t] (nu words) of ``ctr`` = (i, t) around ``nominal`` = nominal[t]."""
    return {"u": sampled_input(key, ctr, nominal, sp)}


class Averager(wiring.Component):
    """The averaging unit (module docstring).

    Parameters
    ----------
    horizon, nu, max_rollouts : H, input channels, NMAX (the cost buffer's depth).
    latencies : core latency per op (``hw.fp`` defaults for the rest), for every datapath and core.
    core_factory : callable ``(op, latency) -> component`` for every float core (default
        :func:`hw.fp.make_core`; the array's emitter passes its black-box hook, so the cores are
        emitted once and the unit's module holds only its own logic).
    """

    def __init__(self, horizon, nu, max_rollouts, latencies=None, core_factory=None):
        for name, value in (("horizon", horizon), ("nu", nu), ("max_rollouts", max_rollouts)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"Averager {name} must be a positive integer, not {value!r}")
        self.horizon, self.nu, self.max_rollouts = horizon, nu, max_rollouts
        self._core = core_factory or make_core
        self.weight_dp = Datapath(trace(weight_fn, WEIGHT_INPUTS, static=("wp",)), latencies, self._core)
        self.sampler_dp = Datapath(trace(sampler_fn, {"key": 2, "ctr": 2, "nominal": nu, "sp": 3 * nu},
                                         static=("key", "sp"), uint32=("key", "ctr")), latencies, self._core)
        self.finish_dp = Datapath(trace(finish_fn, {"acc": ACC_INTERLEAVE * nu, "ws": ACC_INTERLEAVE},
                                        static=("ws",)), latencies, self._core)
        self.latencies = self.weight_dp.latencies
        words = lambda k: data.ArrayLayout(32, k)
        super().__init__({
            "cost_we": In(1), "cost_idx": In(range(max_rollouts)), "cost_j": In(32),
            "n": In(range(max_rollouts + 1)), "mode": In(32), "temperature": In(32),
            "key": In(words(2)), "sp": In(words(3 * nu)), "nominal": In(words(horizon * nu)),
            "start": In(1), "busy": Out(1), "done": Out(1),
            "u_star": Out(words(horizon * nu)), "j_min": Out(32), "j_max": Out(32),
            "weight_sum": Out(32), "finite": Out(range(max_rollouts + 1)),
        })

    def cycles(self, n):
        """Cycles from the ``start`` cycle to the first cycle ``done`` is high, for a batch of ``n``
        rollouts with a finite cost (the passes of the module docstring, checked by the tests)."""
        add, mul = self.latencies["add"], self.latencies["mul"]
        extrema = n + 2
        weights = self.weight_dp.static_settle_cycles + n + self.weight_dp.latency + 3 + (add + 2)
        accumulate = self.sampler_dp.static_settle_cycles + n * self.horizon + self.sampler_dp.latency + mul + add + 4
        finish = self.finish_dp.static_settle_cycles + self.horizon + self.finish_dp.latency + 3
        return extrema + weights + accumulate + finish + 1

    def elaborate(self, platform):
        m = Module()
        H, nu, Q = self.horizon, self.nu, ACC_INTERLEAVE
        lat_add, lat_mul = self.latencies["add"], self.latencies["mul"]
        m.submodules.weight_dp = wdp = self.weight_dp
        m.submodules.sampler_dp = sdp = self.sampler_dp
        m.submodules.finish_dp = fdp = self.finish_dp

        # cost buffer and weight buffer
        m.submodules.costs = costs = Memory(shape=32, depth=self.max_rollouts, init=[])
        cost_w, cost_r = costs.write_port(), costs.read_port(domain="sync")
        m.submodules.weights = weights = Memory(shape=32, depth=self.max_rollouts, init=[])
        wbuf_w, wbuf_r = weights.write_port(), weights.read_port(domain="sync")
        m.d.comb += [cost_w.addr.eq(self.cost_idx), cost_w.data.eq(self.cost_j), cost_w.en.eq(self.cost_we & ~self.busy)]

        n = Signal.like(self.n)
        mode, temp = Signal(32), Signal(32)
        j_min, j_max = Signal(32, init=_POS_INF), Signal(32, init=_NEG_INF)
        finite = Signal.like(self.finite)
        m.d.comb += [self.j_min.eq(j_min), self.j_max.eq(j_max), self.finite.eq(finite)]
        i = Signal(range(self.max_rollouts + 1))
        t = Signal(range(H + 1))
        wait = Signal(range(1024))
        rd_valid = Signal()                       # the buffer read issued last cycle is valid now
        m.d.sync += rd_valid.eq(0)

        # pass 1: extrema (combinational compares on the word just read)
        lt_min, lt_max = self._core("lt", 0), self._core("lt", 0)
        m.submodules.lt_min, m.submodules.lt_max = lt_min, lt_max
        word = cost_r.data
        is_finite = word[23:31] != 0xFF
        m.d.comb += [lt_min.a.eq(word), lt_min.b.eq(j_min), lt_max.a.eq(j_max), lt_max.b.eq(word),
                     lt_min.i_valid.eq(1), lt_max.i_valid.eq(1)]

        # pass 2: weights, the weight sum's partials (one adder, partial q = index mod 8)
        m.d.comb += [wdp.wp[0].eq(j_min), wdp.wp[1].eq(j_max), wdp.wp[2].eq(mode), wdp.wp[3].eq(temp),
                     wdp.j[0].eq(word)]
        w_count = Signal(range(self.max_rollouts + 1))
        ws = [Signal(32, name=f"ws{q}") for q in range(Q)]
        ws_add = self._core("add", lat_add)
        m.submodules.ws_add = ws_add
        q_in = Signal(range(Q))
        ws_sel = Signal(32)
        with m.Switch(q_in):
            for q in range(Q):
                with m.Case(q):
                    m.d.comb += ws_sel.eq(ws[q])
        m.d.comb += [ws_add.a.eq(ws_sel), ws_add.b.eq(wdp.w[0]), ws_add.i_valid.eq(wdp.o_valid & self.busy)]
        q_line = [q_in]
        for k in range(lat_add):
            reg = Signal(range(Q), name=f"ws_q_d{k + 1}")
            m.d.sync += reg.eq(q_line[-1])
            q_line.append(reg)
        with m.If(ws_add.o_valid):
            with m.Switch(q_line[-1]):
                for q in range(Q):
                    with m.Case(q):
                        m.d.sync += ws[q].eq(ws_add.z)
        m.d.comb += [wbuf_w.addr.eq(w_count), wbuf_w.data.eq(wdp.w[0]), wbuf_w.en.eq(wdp.o_valid & self.busy)]
        with m.If(wdp.o_valid & self.busy):
            m.d.sync += [w_count.eq(w_count + 1), q_in.eq(q_in + 1)]

        # pass 3: accumulate; the sampler draws U_i[t], a delay line carries (valid, i, t) to its output
        m.d.comb += [sdp.key[k].eq(self.key[k]) for k in range(2)]
        m.d.comb += [sdp.sp[k].eq(self.sp[k]) for k in range(3 * nu)]
        m.d.comb += [sdp.ctr[0].eq(i), sdp.ctr[1].eq(t)]
        with m.Switch(t):
            for step in range(H):
                with m.Case(step):
                    m.d.comb += [sdp.nominal[c].eq(self.nominal[step * nu + c]) for c in range(nu)]
        feed = Signal()
        m.d.comb += sdp.i_valid.eq(feed)
        tag = data.StructLayout({"v": 1, "i": range(self.max_rollouts + 1), "t": range(H + 1)})
        line = [Signal(tag, name="acc_tag_d0")]
        m.d.comb += [line[0].v.eq(feed), line[0].i.eq(i), line[0].t.eq(t)]
        for k in range(sdp.latency + lat_mul + lat_add):
            reg = Signal(tag, name=f"acc_tag_d{k + 1}")
            m.d.sync += reg.eq(line[-1])
            line.append(reg)
        at_u, at_prod, at_sum = line[sdp.latency], line[sdp.latency + lat_mul], line[-1]
        m.d.comb += [wbuf_r.addr.eq(line[sdp.latency - 1].i)]         # w_i arrives with U_i[t]
        partials = []
        for q in range(Q):
            mem = Memory(shape=32 * nu, depth=H, init=[])
            m.submodules[f"acc{q}"] = mem
            partials.append((mem.read_port(domain="sync"), mem.write_port()))
        finishing = Signal()
        fin_t = Signal(range(H + 1))
        for rd, wr in partials:
            m.d.comb += [rd.addr.eq(line[sdp.latency + lat_mul - 1].t), wr.addr.eq(at_sum.t)]
        old = Signal(32 * nu)
        with m.Switch(at_prod.i[:3]):
            for q in range(Q):
                with m.Case(q):
                    m.d.comb += old.eq(partials[q][0].data)
        summed = Signal(32 * nu)
        for c in range(nu):
            mul, add = self._core("mul", lat_mul), self._core("add", lat_add)
            m.submodules[f"acc_mul{c}"], m.submodules[f"acc_add{c}"] = mul, add
            first = at_prod.i < Q                                      # partials start at +0
            m.d.comb += [mul.a.eq(wbuf_r.data), mul.b.eq(sdp.u[c]), mul.i_valid.eq(1),
                         add.a.eq(Mux(first, Const(0, 32), old[32 * c:32 * c + 32])), add.b.eq(mul.z),
                         add.i_valid.eq(1), summed[32 * c:32 * c + 32].eq(add.z)]
        for q, (rd, wr) in enumerate(partials):
            m.d.comb += [wr.data.eq(summed), wr.en.eq(at_sum.v & (at_sum.i[:3] == q))]

        # pass 4: finish; the partials of step fin_t stream through the finish datapath
        m.d.comb += [fdp.ws[q].eq(ws[q]) for q in range(Q)]
        for q, (rd, wr) in enumerate(partials):
            with m.If(finishing):
                m.d.comb += rd.addr.eq(fin_t)
            # a partial no rollout of this batch reached (q >= n) is +0, not the last batch's value
            m.d.comb += [fdp.acc[q * nu + c].eq(Mux(q < n, rd.data[32 * c:32 * c + 32], 0)) for c in range(nu)]
        m.d.comb += fdp.i_valid.eq(rd_valid & finishing)
        out_t = Signal(range(H + 1))
        u_star = Signal(data.ArrayLayout(32, H * nu))
        m.d.comb += self.u_star.eq(u_star)
        with m.If(fdp.o_valid & finishing):
            with m.Switch(out_t):
                for step in range(H):
                    with m.Case(step):
                        m.d.sync += [u_star[step * nu + c].eq(fdp.u[c]) for c in range(nu)]
            m.d.sync += out_t.eq(out_t + 1)

        m.d.comb += cost_r.addr.eq(i)
        done = Signal()
        m.d.comb += self.done.eq(done)
        with m.FSM():
            with m.State("IDLE"):
                with m.If(self.start):
                    m.d.sync += [n.eq(self.n), mode.eq(self.mode), temp.eq(self.temperature), i.eq(0), t.eq(0),
                                 j_min.eq(_POS_INF), j_max.eq(_NEG_INF), finite.eq(0), done.eq(0),
                                 w_count.eq(0), q_in.eq(0), out_t.eq(0), fin_t.eq(0),
                                 self.weight_sum.eq(0), wait.eq(0)]
                    m.d.sync += [w.eq(0) for w in ws]
                    m.next = "EXTREMA"
            with m.State("EXTREMA"):
                m.d.comb += self.busy.eq(1)
                with m.If(i < n):
                    m.d.sync += [i.eq(i + 1), rd_valid.eq(1)]
                with m.If(rd_valid & is_finite):
                    m.d.sync += finite.eq(finite + 1)
                    with m.If(lt_min.z):
                        m.d.sync += j_min.eq(word)
                    with m.If(lt_max.z):
                        m.d.sync += j_max.eq(word)
                with m.If((i == n) & ~rd_valid):
                    m.d.sync += [i.eq(0), wait.eq(0)]
                    with m.If(finite == 0):
                        m.d.sync += u_star.eq(self.nominal)
                        m.next = "DONE"
                    with m.Else():
                        m.next = "WEIGHTS"
            with m.State("WEIGHTS"):
                m.d.comb += self.busy.eq(1)
                with m.If(wait <= wdp.static_settle_cycles):
                    m.d.sync += wait.eq(wait + 1)
                with m.Elif(i < n):
                    m.d.sync += [i.eq(i + 1), rd_valid.eq(1)]
                m.d.comb += wdp.i_valid.eq(rd_valid)
                with m.If(w_count == n):
                    m.d.sync += [i.eq(0), t.eq(0), wait.eq(0)]
                    m.next = "WEIGHT_SUM"
            with m.State("WEIGHT_SUM"):                 # the last weight's add is in flight
                m.d.comb += self.busy.eq(1)
                m.d.sync += wait.eq(wait + 1)
                with m.If(wait == lat_add + 1):
                    m.d.sync += wait.eq(0)
                    m.next = "ACCUMULATE"
            with m.State("ACCUMULATE"):
                m.d.comb += self.busy.eq(1)
                with m.If(wait <= sdp.static_settle_cycles):
                    m.d.sync += wait.eq(wait + 1)
                with m.Elif(i < n):
                    m.d.comb += feed.eq(1)
                    with m.If(t == H - 1):
                        m.d.sync += [t.eq(0), i.eq(i + 1)]
                    with m.Else():
                        m.d.sync += t.eq(t + 1)
                with m.Else():
                    m.d.sync += wait.eq(wait + 1)
                    with m.If(wait == sdp.static_settle_cycles + len(line) + 1):
                        m.d.sync += wait.eq(0)
                        m.next = "FINISH"
            with m.State("FINISH"):
                m.d.comb += [self.busy.eq(1), finishing.eq(1)]
                with m.If(wait <= fdp.static_settle_cycles):
                    m.d.sync += wait.eq(wait + 1)
                with m.Elif(fin_t < H):
                    m.d.sync += [fin_t.eq(fin_t + 1), rd_valid.eq(1)]
                with m.If(out_t == H):
                    m.d.sync += self.weight_sum.eq(fdp.weight_sum[0])
                    m.next = "DONE"
            with m.State("DONE"):
                m.d.sync += done.eq(1)
                m.next = "IDLE"
        return m

