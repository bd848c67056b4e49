"""amaranth.sim driver for a compiled datapath, shared by the dataflow tests (spatial and folded)."""

import numpy as np
from amaranth.sim import Simulator


def simulate_datapath(dp, streamed, static):
    """Outputs of ``dp`` under amaranth.sim, one input set every ``ii`` cycles from reset (1 for the
    spatial datapath), the static groups held: group -> (N, k) uint32."""
    ii, n = getattr(dp, "ii", 1), len(next(iter(streamed.values())))
    out = {g: [] for g in dp.graph.outputs}

    async def bench(ctx):
        for g, v in static.items():
            ctx.set(getattr(dp, g), [int(w) for w in v])
        for cycle in range(n * ii + dp.latency + 1):
            feed = cycle % ii == 0 and cycle // ii < n
            if feed:
                for g, v in streamed.items():
                    ctx.set(getattr(dp, g), [int(w) for w in v[cycle // ii]])
            ctx.set(dp.i_valid, int(feed))
            if ctx.get(dp.o_valid):
                for g in out:
                    out[g].append(list(ctx.get(getattr(dp, g))))
            await ctx.tick()

    sim = Simulator(dp)
    sim.add_clock(1e-6)
    sim.add_testbench(bench)
    sim.run()
    return {g: np.array(v, dtype=np.uint32) for g, v in out.items()}
