"""Host work per control step, without the engine: host sampling, on-chip sampling, on-chip averaging.

``python bench/host_step_time.py [--n 200 2000] [--steps 50]``: the controller's own time per
:meth:`host.mppi.MPPIController.step` (median over ``--steps``) on the reach scenario, with an engine
that answers at once (the golden engine's reply to the first batch, replayed), so only what the host
computes is timed: drawing U (host sampling), regenerating U with ``onchip_inputs`` and the float64
weighted average (on-chip sampling), or nothing of size N x H (on-chip averaging: the nominal shift
and the reply's u*). One thread, numpy on this machine's CPU.
"""

import argparse
import statistics
import sys
import time

import numpy as np

from host.engines import GoldenEngine
from host.mppi import MPPIController
from host.scenario import load_scenario

X0 = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], np.float32)
MODES = {"host sampling": ("host", "host"), "on-chip sampling": ("onchip", "host"),
         "on-chip averaging": ("onchip", "onchip")}


class Replay:
    """An engine that computes its first reply with the golden model and returns it ever after."""

    def __init__(self, cfg):
        self.cfg, self.golden, self.reply = cfg, GoldenEngine(cfg), {}

    def _once(self, name, *args, **kwargs):
        if name not in self.reply:
            self.reply[name] = getattr(self.golden, name)(*args, **kwargs)
        return self.reply[name]

    def costs(self, *args):
        return self._once("costs", *args)

    def costs_sampled(self, *args):
        return self._once("costs_sampled", *args)

    def mppi_step(self, *args, **kwargs):
        return self._once("mppi_step", *args, **kwargs)


def step_time_s(n, source, averaging, steps):
    scenario = load_scenario("reach", {"rollouts": n, "sampling_source": source, "averaging": averaging})
    controller = MPPIController(Replay(scenario.array_config()), scenario.cost_params(), scenario.mppi_config())
    controller.step(X0)                                    # the golden reply, not timed
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        controller.step(X0)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[200, 2000])
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args(argv)
    print("| host work per control step (median, ms) | " + " | ".join(f"N = {n}" for n in args.n) + " |")
    print("|---|" + "---:|" * len(args.n))
    for label, (source, averaging) in MODES.items():
        cells = [f"{1e3 * step_time_s(n, source, averaging, args.steps):.2f}" for n in args.n]
        print(f"| {label} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
