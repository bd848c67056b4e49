"""On-chip averaging seen from the host (golden engine only): the ``averaging`` key and its checks, the
controller's step through ``engine.mppi_step`` (u* taken bit for bit, no inputs regenerated), a batch
without a finite cost, host averaging unchanged, and the bytes on the link per control step."""

import json

import numpy as np
import pytest

import host.mppi.controller as controller_module
from host.closed_loop import flight_metrics, fly
from host.engines import GoldenEngine
from host.mppi import MPPIConfig, MPPIController, rollout_weights, weighted_sequence
from host.scenario import load_scenario
from hw.mppi.average import MppiResult

ONCHIP = {"sampling_source": "onchip", "averaging": "onchip"}
X0 = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], np.float32)


def test_bad_averaging_is_refused_naming_the_value():
    with pytest.raises(ValueError, match="averaging 'gpu' unknown"):
        MPPIConfig(averaging="gpu")
    with pytest.raises(ValueError, match="averaging 'onchip' needs sampling_source 'onchip', not 'host'"):
        MPPIConfig(averaging="onchip")
    with pytest.raises(ValueError, match="weighting 'median' is host-only; averaging 'onchip' has normalized, lambda"):
        MPPIConfig(sampling_source="onchip", averaging="onchip", weighting="median")
    with pytest.raises(ValueError, match="finite h > 0 \\(also in float32\\), not 1e\\+39"):
        MPPIConfig(sampling_source="onchip", averaging="onchip", h=1e39)
    with pytest.raises(ValueError, match="finite lam > 0 \\(also in float32\\), not 1e-50"):
        MPPIConfig(sampling_source="onchip", averaging="onchip", weighting="lambda", lam=1e-50)
    MPPIConfig(sampling_source="onchip", averaging="onchip", weighting="lambda", lam=2.0)     # fine
    MPPIConfig(weighting="median", h=1e39)                  # host averaging keeps its float64 weights
    with pytest.raises(ValueError, match="'averaging' must be one of host, onchip, not 'gpu'"):
        load_scenario("reach", {"averaging": "gpu"})
    with pytest.raises(ValueError, match="'averaging' = 'onchip' needs 'sampling_source' = 'onchip', not 'host'"):
        load_scenario("reach", {"averaging": "onchip"})
    with pytest.raises(ValueError, match="'weighting' = 'median' is host-only"):
        load_scenario("obstacle", ONCHIP)                   # the obstacle scenario weighs by the median
    with pytest.raises(ValueError, match="scenario field 'lambda': .* not 1e-50"):
        load_scenario("reach", {**ONCHIP, "weighting": "lambda", "lambda": 1e-50})
    scenario = load_scenario("reach", ONCHIP)
    assert load_scenario("reach")["averaging"] == "host" and scenario.mppi_config().averaging == "onchip"
    assert scenario.array_config().averaging == "onchip" and load_scenario("reach").array_config().averaging == "host"

    class CostsOnly:                                        # an engine without the whole MPPI iteration
        cfg = scenario.array_config()
    with pytest.raises(ValueError, match="needs an engine with mppi_step; CostsOnly has none"):
        MPPIController(CostsOnly(), scenario.cost_params(), scenario.mppi_config())


class MppiRecorder:
    """An engine that has nothing but ``mppi_step`` (the golden one), recording every call."""

    def __init__(self, cfg):
        self.cfg, self.golden, self.calls = cfg, GoldenEngine(cfg), []

    def mppi_step(self, x0, nominal, sp, params, n, **kwargs):
        res = self.golden.mppi_step(x0, nominal, sp, params, n, **kwargs)
        self.calls.append((x0.copy(), nominal.copy(), sp, params, n, kwargs, res))
        return res


def test_onchip_averaging_flies_on_the_chips_u_star(monkeypatch, tmp_path):
    """A 1 s reach flight, N = 200: every step's u* is bitwise an independent GoldenEngine.mppi_step of
    the same inputs, the command is u*[0] (smoothing off), the next nominal is u* shifted, no input is regenerated on
    the host, and the metrics and the sweep summary cope with the NaN mean and effective samples."""
    def no_regeneration(*args):
        raise AssertionError("the controller regenerated the inputs in on-chip averaging mode")
    monkeypatch.setattr(controller_module, "onchip_inputs", no_regeneration)
    scenario = load_scenario("reach", {**ONCHIP, "duration_s": 1.0, "smoothing.window": 1})
    engine = MppiRecorder(scenario.array_config())
    flight = fly(scenario, engine, progress=False)
    assert len(engine.calls) == scenario.control_steps == 50
    independent = GoldenEngine(scenario.array_config())
    previous = None
    for k, (x0, nominal, sp, p, n, kwargs, res) in enumerate(engine.calls):
        assert sp.batch == k and sp.seed == scenario["seed"] and n == 200
        assert kwargs == {"weighting": "normalized", "h": 20.0, "lam": 1.0}
        again = independent.mppi_step(x0, nominal, sp, p, n, **kwargs)
        assert np.array_equal(again.u_star.view(np.uint32), res.u_star.view(np.uint32))
        assert np.array_equal(flight.commands[k], res.u_star[0].astype(np.float64))
        if previous is not None:                            # the standard warm start: u* shifted by one
            assert np.array_equal(nominal, np.concatenate([previous[1:], previous[-1:]]))
        previous = res.u_star
        assert flight.j_stats[k, 0] == res.j_min and flight.j_stats[k, 1] == res.j_max
    assert np.isnan(flight.j_stats[:, 2]).all() and np.isnan(flight.effective_samples).all()
    metrics = flight_metrics(scenario, flight, "golden")
    error0 = float(np.linalg.norm(scenario["target"]))
    assert metrics["averaging"] == "onchip" and metrics["final_error_m"] < 0.1 * error0       # it flies
    assert metrics["mean_effective_samples"] is None and metrics["nonfinite_costs"] == 0
    json.dumps(metrics, allow_nan=False)

    from host.sweep.grid import expand_runs
    from host.sweep.summary import write_summary
    from host.sweep.worker import execute_run
    spec, = expand_runs(["reach"], [1], overrides={**ONCHIP, "duration_s": 0.2, "rollouts": 16})
    record = execute_run(spec, "golden")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / f"{spec.run_id}.json").write_text(json.dumps(record))
    cell, = write_summary(tmp_path, executor={"kind": "test"})
    assert cell["finished"] == 1 and cell["params"]["averaging"] == "onchip"


class ScriptedChip:
    """An engine whose ``mppi_step`` returns the scripted number of finite costs, u* = nominal + 1."""

    def __init__(self, cfg, finite):
        self.cfg, self.finite = cfg, list(finite)

    def mppi_step(self, x0, nominal, sp, params, n, **kwargs):
        finite = self.finite.pop(0)
        u_star = nominal if finite == 0 else nominal + np.float32(1.0)
        return MppiResult(u_star, np.float32(np.inf if finite == 0 else 1.0), np.float32(-np.inf if finite == 0 else 2.0),
                          np.float32(finite > 0), finite, None)


def test_a_batch_without_a_finite_cost_keeps_the_previous_command():
    scenario = load_scenario("reach", {**ONCHIP, "rollouts": 16, "horizon": 5})
    controller = MPPIController(ScriptedChip(scenario.array_config(), [16, 0, 13]), scenario.cost_params(),
                                scenario.mppi_config())
    first = controller.step(X0)
    assert not first.kept_previous and first.nonfinite == 0 and (first.j_min, first.j_max) == (1.0, 2.0)
    command, sequence = first.command.copy(), controller.u_star.copy()
    kept = controller.step(X0)                                    # finite == 0: the chip's nominal is ignored
    assert kept.kept_previous and kept.nonfinite == 16 and np.isnan([kept.j_min, kept.j_mean]).all()
    assert np.array_equal(kept.command, command) and np.array_equal(controller.u_star, sequence)
    assert np.array_equal(controller.u_current, command) and controller.batches_without_finite_cost == 1
    third = controller.step(X0)
    assert third.nonfinite == 3 and not third.kept_previous and controller.nonfinite_costs == 19
    assert controller.batch == 3 and not np.array_equal(third.command, command)


class HostAveragingRecorder:
    """The golden engine's costs and sampled costs; ``mppi_step`` must not be called."""

    def __init__(self, cfg):
        self.cfg, self.golden, self.batches = cfg, GoldenEngine(cfg), []

    def costs(self, x0, u_seq, params):
        j = self.golden.costs(x0, u_seq, params)
        self.batches.append((u_seq, j))
        return j

    def costs_sampled(self, x0, nominal, sp, params, n):
        return self.costs(x0, self.golden._sampled_inputs(x0, nominal, sp, params, n), params)

    def mppi_step(self, *args, **kwargs):
        raise AssertionError("host averaging called mppi_step")


@pytest.mark.parametrize("source", ["host", "onchip"])
def test_host_averaging_is_unchanged(source):
    """With averaging = host (the default) the controller still averages in float64 on the host, and a
    flight is byte-identical to the one of a scenario that does not name the key."""
    raw = {"sampling_source": source, "duration_s": 0.3, "smoothing.window": 1}     # the average itself commanded
    default = load_scenario("obstacle", raw)
    explicit = load_scenario("obstacle", {**raw, "averaging": "host"})
    assert default.mppi_config() == explicit.mppi_config() and default.mppi_config().averaging == "host"
    engine = HostAveragingRecorder(default.array_config())
    flights = [fly(default, engine, progress=False), fly(explicit, GoldenEngine(explicit.array_config()), progress=False)]
    for name in ("commands", "states", "fine_positions", "j_stats", "effective_samples", "nonfinite"):
        a, b = (np.ascontiguousarray(getattr(f, name)) for f in flights)
        assert a.tobytes() == b.tobytes(), name
    for k, (u_seq, j) in enumerate(engine.batches):                 # the float64 host average, median weights
        assert np.array_equal(flights[0].commands[k], weighted_sequence(rollout_weights(j, "median", h=6.0), u_seq)[0])
    assert np.isfinite(flights[0].effective_samples).all() and np.isfinite(flights[0].j_stats).all()


class ByteCounter:
    """The golden engine, counting the bytes of what the controller hands it and gets back, by hand:
    4 per register word (N, x0, params, sampling words, 3 averaging words, CTRL and STATUS), the input
    arrays' own bytes, 8 per cost or u* result word (64-bit stream beats)."""

    def __init__(self, cfg):
        self.cfg, self.golden, self.sent, self.received = cfg, GoldenEngine(cfg), 0, 0

    def _registers(self, x0, params, extra_words=0):
        self.sent += 4 * (1 + x0.size + params.to_vector().size + extra_words + 2)

    def costs(self, x0, u_seq, params):
        self._registers(x0, params)
        self.sent += u_seq.nbytes
        j = self.golden.costs(x0, u_seq, params)
        self.received += 8 * j.size
        return j

    def costs_sampled(self, x0, nominal, sp, params, n):
        self._registers(x0, params, sp.words().size)
        self.sent += nominal.nbytes
        self.received += 8 * n
        return self.golden.costs_sampled(x0, nominal, sp, params, n)

    def mppi_step(self, x0, nominal, sp, params, n, **kwargs):
        self._registers(x0, params, sp.words().size + 3)    # AVG_ENABLE, AVG_MODE, AVG_TEMPERATURE
        self.sent += nominal.nbytes
        res = self.golden.mppi_step(x0, nominal, sp, params, n, **kwargs)
        self.received += 8 * (res.u_star.size + 4)
        return res


@pytest.mark.parametrize("n", [200, 2000])
def test_link_bytes_per_step_match_what_the_controller_sends(n):
    from host.link import LINK_MODES, link_bytes, link_mode
    from hw.kernel.quadrotor import PARAMS
    regs = 4 * (1 + 13 + PARAMS.size + 2)          # N, x0, p, CTRL and STATUS; + 14 sampling, 3 averaging words
    expected = {"host_sampling": (regs + 400 * n, 8 * n), "onchip_sampling": (regs + 56 + 400, 8 * n),
                "onchip_averaging": (regs + 56 + 12 + 400, 8 * (25 * 4 + 4))}
    for source, averaging in (("host", "host"), ("onchip", "host"), ("onchip", "onchip")):
        scenario = load_scenario("reach", {"rollouts": n, "sampling_source": source, "averaging": averaging})
        mode = link_mode(source, averaging)
        counter = ByteCounter(scenario.array_config())
        controller = MPPIController(counter, scenario.cost_params(), scenario.mppi_config())
        for _ in range(2):
            controller.step(X0)
        counted = link_bytes(scenario.array_config(), mode, n)
        assert (counted.to_chip_total, counted.from_chip_total) == expected[mode]
        assert (2 * counted.to_chip_total, 2 * counted.from_chip_total) == (counter.sent, counter.received), mode
    assert max(link_bytes(scenario.array_config(), "onchip_averaging", n).to_chip_total,
               link_bytes(scenario.array_config(), "onchip_averaging", n).from_chip_total) <= 1024
    with pytest.raises(ValueError, match="link mode 'gpu' unknown"):
        link_bytes(scenario.array_config(), "gpu", n)
    with pytest.raises(ValueError, match=f"n = {n + 1} rollouts; the array takes 1 to {n}"):
        link_bytes(scenario.array_config(), "host_sampling", n + 1)
    assert len(LINK_MODES) == 3
