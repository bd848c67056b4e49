"""Place and route on Lattice ECP5: Yosys ``synth_ecp5`` then ``nextpnr-ecp5``, out of context, cached.

Units (:data:`UNITS`), the same as ``mppi-accel synth``'s: a float core, the rollout and terminal
datapaths, a rollout stage, a pipeline, the whole array (from :func:`hw.rollout.emit.build_array`).

Out of context, with registered ports: nextpnr times only register-to-register paths, and a unit's
ports are not registers (a latency-1 compare has none inside either), so each unit is implemented
inside a wrapper (:func:`ooc_wrapper`) that puts one register on every input and every output, on
the unit's clock. Every path of the unit is then timed, from the register that would feed it in a
real design to the one it feeds. The wrapper's flip-flops are counted from the netlist (those
driving ``ooc_in_*`` / ``ooc_out_*`` nets) and subtracted: ``ff`` is the unit's own, ``ff_wrapper``
the wrapper's. ``--out-of-context`` leaves out I/O buffers and the global clock network (the clock
is routed on general routing, as nextpnr does out of context).

Steps: (1) for a unit with submodules, a per-module Yosys estimate (each distinct module once,
children black-boxed, times its instance count; cores come from the cache): if that exceeds the
device the unit is reported as not fitting, naming the resource and both counts, without the long
flat synthesis or placement; (2) ``synth_ecp5`` of the wrapped unit, flattened (:mod:`.flow`,
family ``"ecp5"``), whose counts are checked against the device again; (3) nextpnr once per seed
(:mod:`.nextpnr`, target ``freq_mhz``), each run cached under a key of the synthesis key (Verilog
texts, script, Yosys version), nextpnr's version, the device, the seed, the target and the router's
stall limit. A seed whose router stalls (:class:`~.nextpnr.RouterWatch`: router2 never gives up on its
own) or gives up is reported as not routed, with the least overused wire count it reached, in bounded
time. fmax is the median over the routed seeds (``fmax_best_mhz`` the best); resources and the
critical path are the median routed seed's.

Each call writes its Verilog into a folder of its own (two runs of one shape at once do not share
files); the netlists and results meet in the content-addressed cache.
"""

import re
import statistics
import sys
import tempfile
import time
from contextlib import nullcontext
from pathlib import Path

from . import cache, ecp5
from .flow import SynthUnit, netlist_path, synthesize
from .nextpnr import (STALL_ITERATIONS, NextpnrError, Unroutable, check_placer, check_router, check_stall,
                      nextpnr_command, nextpnr_version, read_report, run_nextpnr)

__all__ = ["UNITS", "DEFAULT_FREQ_MHZ", "IMPLEMENT_DIR", "check_request", "seed_list", "unit_verilog", "ooc_wrapper",
           "verilog_ports", "implement_design", "implement"]

#: What can be implemented (``--core``, or ``--unit`` for the others).
UNITS = ("core", "rollout", "terminal", "stage", "pipeline", "array")
#: Clock target given to nextpnr (MHz): above every unit's reach, so the placer optimises for speed.
DEFAULT_FREQ_MHZ = 250.0
#: ``build/implement`` at the repository root: the cache and the Verilog written for implementation.
IMPLEMENT_DIR = Path(__file__).resolve().parents[2] / "build" / "implement"
_PORT = re.compile(r"^\s*(input|output)\s+(?:wire\s+|reg\s+)?(?:signed\s+)?(?:\[(\d+):(\d+)\]\s*)?(\\?\S+?)\s*;",
                   re.MULTILINE)
_WRAPPED = re.compile(r"^ooc_(in|out)_")


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, not {value!r}")
    return value


def seed_list(seeds):
    """The placement seeds of a request: an integer K means seeds 1 .. K, a sequence the seeds it names
    (integers >= 1, no repeats); ``ValueError`` naming the bad value."""
    if isinstance(seeds, (list, tuple)):
        if not seeds or len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds must be distinct integers >= 1, not {list(seeds)!r}")
        return tuple(_positive("A seed", s) for s in seeds)
    return tuple(range(1, _positive("Number of seeds", seeds) + 1))


def check_request(unit, device, seeds, op=None, latency=None, pipelines=1, horizon=25, stage_size=1,
                  max_rollouts=256, model="quadrotor", freq_mhz=DEFAULT_FREQ_MHZ, fold=None):
    """Check everything about a request before any Verilog, Yosys or nextpnr work.

    ``fold``: a :class:`hw.config.Fold` (the array's datapaths folded on it) or ``None`` (spatial);
    checked against the model's stage graphs.

    ``latency`` may be ``"max"`` (the op's :data:`hw.fp.MAX_LATENCY`) or ``None`` (its default).
    Returns the resolved ``(device, latency)``; raises ``ValueError`` naming the bad value.
    """
    if unit not in UNITS:
        raise ValueError(f"Unknown unit {unit!r}; expected one of {', '.join(UNITS)}")
    device = ecp5.get_device(device)
    seed_list(seeds)
    if isinstance(freq_mhz, bool) or not isinstance(freq_mhz, (int, float)) or not freq_mhz > 0:
        raise ValueError(f"Clock target must be a frequency > 0 MHz, not {freq_mhz!r}")
    if unit == "core":
        from hw.fp import MAX_LATENCY, check_op, resolve_latency
        check_op(op)
        if latency == "max":
            latency = MAX_LATENCY[op]
        return device, resolve_latency(op, latency)
    if op is not None or latency is not None:
        raise ValueError("--latency (and the op) apply to a core only")
    from hw.config import ArrayConfig
    ArrayConfig(pipelines=pipelines, horizon=horizon, stage_size=stage_size, max_rollouts=max_rollouts, model=model,
                fold=fold)
    return device, None


def _files_below(top, paths):
    """The files (of ``paths``, one module each, named ``<module>.v``) ``top`` needs, itself included."""
    texts = {Path(p).stem: Path(p).read_text() for p in paths}
    needed, todo = set(), [top]
    while todo:
        name = todo.pop()
        if name in needed:
            continue
        needed.add(name)
        todo += [m for m in texts if m not in needed and re.search(rf"^\s*\\?{re.escape(m)}\s", texts[name], re.M)]
    return tuple(Path(p) for p in paths if Path(p).stem in needed)


def unit_verilog(unit, out_dir, op=None, latency=None, pipelines=1, horizon=25, stage_size=1, max_rollouts=256,
                 model="quadrotor", fold=None):
    """Write a unit's Verilog under ``out_dir``; return ``(files, top, rollout_steps_per_cycle)``.

    ``rollout_steps_per_cycle``: rollout steps (x_{t+1} = F(x_t, u_t) with its running cost) the unit
    finishes per clock in steady state: 1 for a rollout datapath and for a stage (one step per cycle
    whatever S), K for a pipeline, P x K = P x H / S for the array, each divided by II when folded
    (``fold``, a :class:`hw.config.Fold`: one step every II cycles per datapath); ``None`` for a core
    and the terminal datapath (no rollout steps).
    """
    out_dir = Path(out_dir)
    if unit == "core":
        from hw.emit import write_verilog
        from hw.fp import core_name, make_core
        name = core_name(op, latency)
        return (write_verilog(make_core(op, latency), name, out_dir / "fp"),), name, None
    from hw.config import ArrayConfig
    from hw.rollout.emit import build_array
    cfg = ArrayConfig(pipelines=pipelines, horizon=horizon, stage_size=stage_size, max_rollouts=max_rollouts,
                      model=model, fold=fold)
    design = build_array(cfg)
    files = design.library.write(out_dir / "array" / cfg.tag)
    role, steps = {"rollout": ("rollout", 1), "terminal": ("terminal", None), "stage": ("stage", 1),
                   "pipeline": ("pipeline", cfg.stages), "array": ("array", pipelines * cfg.stages)}[unit]
    top = design.modules[role]
    if top not in design.library.texts:
        raise RuntimeError(f"module {top} not emitted; modules: {', '.join(design.library.texts)}")
    return _files_below(top, files), top, steps / design.ii if steps and design.ii > 1 else steps


def verilog_ports(text, top):
    """``[(direction, width, name), ...]`` of module ``top`` in ``text`` (Yosys ``write_verilog``
    output, as Amaranth emits it: one ``input`` / ``output`` declaration per port), in order.

    A text parse, since the Verilog is all :func:`implement_design` gets;
    tests/test_implement.py checks it against the component's own signature, so a change in the
    emitted form fails there rather than here."""
    body = re.search(rf"^module\s+\\?{re.escape(top)}\s*\(.*?^endmodule", text, re.M | re.S)
    if body is None:
        raise RuntimeError(f"module {top} not found in its Verilog")
    ports = [(d, int(hi) - int(lo) + 1 if hi else 1, name.lstrip("\\")) for d, hi, lo, name in _PORT.findall(body.group(0))]
    if not ports:
        raise RuntimeError(f"module {top}: no port declarations found")
    return ports


def ooc_wrapper(text, top, wrapper):
    """Verilog of module ``wrapper``: ``top`` (whose Verilog is ``text``) with a register on every port.

    Every input but ``clk`` goes through a register ``ooc_in_<port>``, every output comes from a
    register ``ooc_out_<port>``, all on ``clk`` (the wrapper's, passed to ``top`` when it has one).
    """
    ports = verilog_ports(text, top)
    has_clk = any(name == "clk" for _, _, name in ports)
    lines = [f"module {wrapper}(clk, {', '.join(n for _, _, n in ports if n != 'clk')});", "  input clk;"]
    conns = [".clk(clk)"] if has_clk else []
    for direction, width, name in ports:
        if name == "clk":
            continue
        rng = f"[{width - 1}:0] " if width > 1 else ""
        lines.append(f"  {direction} {rng}{name};")
        if direction == "input":
            lines += [f"  reg {rng}ooc_in_{name};", f"  always @(posedge clk) ooc_in_{name} <= {name};"]
            conns.append(f".{name}(ooc_in_{name})")
        else:
            lines += [f"  wire {rng}ooc_unit_{name};", f"  reg {rng}ooc_out_{name};",
                      f"  always @(posedge clk) ooc_out_{name} <= ooc_unit_{name};", f"  assign {name} = ooc_out_{name};"]
            conns.append(f".{name}(ooc_unit_{name})")
    lines += [f"  {top} unit ({', '.join(conns)});", "endmodule", ""]
    return "\n".join(lines)


def wrapper_ffs(netlist, top):
    """Flip-flops of the :func:`ooc_wrapper` registers in its flattened ``synth_ecp5`` netlist (Yosys JSON).

    Exactly those whose D is an input port bit of the wrapper or whose Q is an output port bit: the
    unit's own registers are fed by the wrapper's input registers and feed its output registers, never
    a port directly. (Net names inside do not survive: ``ooc_in_a`` and the unit's ``a`` are one net.)
    """
    module = netlist["modules"][top]
    ins = {b for name, p in module["ports"].items() if p["direction"] == "input" for b in p["bits"]}
    outs = {b for p in module["ports"].values() if p["direction"] == "output" for b in p["bits"]}
    return sum(1 for c in module.get("cells", {}).values() if c["type"] == "TRELLIS_FF"
               and (any(b in ins for b in c["connections"].get("DI", []))
                    or any(b in outs for b in c["connections"].get("Q", []))))


def _progress(message):
    print(f"mppi-accel implement: {message}", file=sys.stderr, flush=True)


def _not_fitting(name, device, problems, source, start, extra):
    message = ecp5.does_not_fit_message(name, problems, device, source)
    _progress(message)
    counts = extra.get("yosys", {})  # the pre-placement counts stand in for the placed ones
    return {"unit_top": name, "device": device.name, "part": device.part, "fits": False, "message": message,
            **counts, **(ecp5.percentages(counts, device) if counts else {}), "counts_from": "yosys",
            "critical_path": None,
            "fit_problems": [{"resource": k, "needed": n, "available": a} for k, n, a in problems],
            "fmax_mhz": None, "fmax_best_mhz": None, "seconds": round(time.monotonic() - start, 3), **extra}


def implement_design(files, top, device="ecp5-85", seeds=3, freq_mhz=DEFAULT_FREQ_MHZ, cache_dir=None,
                     use_cache=True, rollout_steps_per_cycle=None, jobs=2, timeout_s=None, router="router1",
                     placer="heap", stall_iterations=STALL_ITERATIONS):
    """Implement module ``top`` of ``files`` on ``device``: see the module docstring (``seeds``: see
    :func:`seed_list`; ``router``, ``placer``: nextpnr's, :data:`hw.synth.nextpnr.ROUTERS`,
    :data:`hw.synth.nextpnr.PLACERS`; ``stall_iterations``: :class:`hw.synth.nextpnr.RouterWatch`).

    Returns
    -------
    dict
        ``device``, ``part``, ``unit_top``, ``fits``; when it fits: ``lut4``, ``ff`` (the unit's),
        ``ff_wrapper``, ``mult18``, ``alu54``, ``dp16kd``, ``lutram`` (placed, nextpnr's report),
        ``lut4_pct`` / ``ff_pct`` / ``mult18_pct`` / ``dp16kd_pct``, ``fmax_mhz`` (median over the
        routed seeds; ``None`` when none routed), ``fmax_best_mhz``, ``fmax_by_seed`` (``None`` for a
        seed that did not route), ``seeds`` (the list), ``routed_by_seed`` (seed -> bool),
        ``routed_seeds`` (how many), ``overused_by_seed`` (seed -> least overused wires, for the
        seeds that did not route) and ``unrouted_reasons`` (seed -> why it stopped), ``target_mhz``, ``critical_path``, ``yosys`` (the
        pre-placement counts), ``pnr_seconds`` (per seed, of the run that produced it),
        ``synth_seconds``, ``cached``, ``seconds`` (this call), ``rollout_steps_per_cycle`` and
        ``rollout_steps_per_s``, ``tool``; when it does not: ``message``, ``fit_problems`` and the Yosys
        counts in place of the placed ones (``counts_from`` = ``"yosys"``), fmax ``None``.
    """
    start = time.monotonic()
    device = ecp5.get_device(device)
    seeds = seed_list(seeds)
    check_stall(stall_iterations)
    cache_dir = Path(cache_dir or IMPLEMENT_DIR / "cache")
    files = tuple(Path(f) for f in files)
    extra = {"rollout_steps_per_cycle": rollout_steps_per_cycle, "rollout_steps_per_s": None}
    if len(files) > 1:  # (1) per-module estimate: cheap, and enough to refuse a unit that cannot fit
        from .hierarchy import units_from_hierarchy
        _progress(f"{top}: per-module Yosys estimate ({len(files)} modules) for {device.name}")
        estimate = synthesize(units_from_hierarchy(files, top), mode="per-module", jobs=jobs, cache_dir=cache_dir,
                              device=device, family="ecp5")
        if estimate["fit_problems"]:
            return _not_fitting(top, device, estimate["fit_problems"], "Yosys synth_ecp5 per-module counts, "
                                "before placement", start, {**extra, "yosys": _counts(estimate)})
    wrapper = f"ooc_{top}"
    with tempfile.TemporaryDirectory(prefix="mppi-impl-") as tmp:
        wrap = Path(tmp) / f"{wrapper}.v"
        top_file = next(f for f in files if f.stem == top) if any(f.stem == top for f in files) else files[-1]
        wrap.write_text(ooc_wrapper(top_file.read_text(), top, wrapper))
        _progress(f"{top}: Yosys synth_ecp5 (flat, registered ports)")
        synth = synthesize([SynthUnit((*files, wrap), wrapper)], mode="flat", cache_dir=cache_dir, use_cache=use_cache,
                           device=device, family="ecp5")
    key = synth["units"][0]["hash"]
    if synth["fit_problems"]:
        return _not_fitting(top, device, synth["fit_problems"], "Yosys synth_ecp5 counts, before placement",
                            start, {**extra, "yosys": _counts(synth)})
    netlist = netlist_path(key, cache_dir)
    import json
    n_wrap = wrapper_ffs(json.loads(netlist.read_text()), wrapper)
    runs = []
    for k, seed in enumerate(seeds):
        runs.append(_place_and_route(netlist, key, device, seed, freq_mhz, cache_dir, use_cache, timeout_s,
                                     f"{top} on {device.name}, seed {seed} ({k + 1}/{len(seeds)})", router, placer,
                                     stall_iterations))
        if isinstance(runs[-1], list):  # nextpnr's own "does not fit"
            return _not_fitting(top, device, runs[-1], "nextpnr-ecp5", start, {**extra, "yosys": _counts(synth)})
    routed = [r for r in runs if r["routed"]]
    timed = [r for r in routed if r["fmax_mhz"] is not None]
    median = statistics.median(r["fmax_mhz"] for r in timed) if timed and len(timed) == len(routed) else None
    pick = sorted(timed, key=lambda r: r["fmax_mhz"])[(len(timed) - 1) // 2] if timed else (routed or runs)[0]
    used = dict(pick["used"])
    used["ff_wrapper"], used["ff"] = n_wrap, used["ff"] - n_wrap
    steps_per_s = median * 1e6 * rollout_steps_per_cycle if median and rollout_steps_per_cycle else None
    return {
        "unit_top": top, "device": device.name, "part": device.part, "package": device.package, "speed": device.speed,
        "fits": True, **used, **ecp5.percentages(used, device),
        "fmax_mhz": round(median, 2) if median else None,
        "fmax_best_mhz": round(max(r["fmax_mhz"] for r in timed), 2) if timed else None,
        "fmax_by_seed": {str(r["seed"]): r["fmax_mhz"] for r in runs}, "seeds": list(seeds),
        "routed_by_seed": {str(r["seed"]): r["routed"] for r in runs}, "routed_seeds": len(routed),
        "overused_by_seed": {str(r["seed"]): r["overused_wires"] for r in runs if not r["routed"]},
        "unrouted_reasons": {str(r["seed"]): r["message"] for r in runs if not r["routed"]},
        "stall_iterations": stall_iterations,
        "target_mhz": freq_mhz, "router": router, "placer": placer, "critical_path": pick["critical_path"], "critical_path_seed": pick["seed"],
        "yosys": _counts(synth), "synth_seconds": round(synth["units"][0]["timings_s"]["yosys_wall"], 3),
        "pnr_seconds": [r["pnr_seconds"] for r in runs], "cached": synth["cached"] and all(r["cached"] for r in runs),
        "rollout_steps_per_cycle": rollout_steps_per_cycle, "rollout_steps_per_s": steps_per_s,
        "tool": f"{synth['tool']}, {nextpnr_version()}", "seconds": round(time.monotonic() - start, 3),
    }


def _mhz(value):
    return "no timed path" if value is None else f"{value:.1f} MHz"


def _counts(synth):
    return {k: synth[k] for k in ecp5.RESOURCE_NAMES}


def _place_and_route(netlist, synth_key, device, seed, freq_mhz, cache_dir, use_cache, timeout_s, label,
                     router="router1", placer="heap", stall_iterations=STALL_ITERATIONS):
    """One nextpnr run (or its cache entry): a dict (``routed`` false, with ``overused_wires`` and
    ``message``, when the router stalled or gave up), or a list of (resource, needed, available) if it
    does not fit."""
    command = " ".join(nextpnr_command("{netlist}", device, seed, freq_mhz, router=router, placer=placer))
    key = cache.cache_key([synth_key], "nextpnr-ecp5", f"{command} (stall {stall_iterations})", nextpnr_version())
    hit = cache.load(key, cache_dir) if use_cache else None
    if hit is not None:
        _progress(f"{label}: {_outcome(hit)} (cached; nextpnr took {hit['pnr_seconds']:.1f} s)")
        return {**hit, "cached": True}
    _progress(f"{label}: nextpnr-ecp5 placing and routing")
    with tempfile.TemporaryDirectory(prefix="mppi-pnr-") as tmp:
        try:
            report, wall = run_nextpnr(netlist, device, seed, freq_mhz, tmp, timeout_s, router, placer,
                                       stall_iterations)
        except Unroutable as error:
            used = {k: error.utilisation.get(b, (0, 0))[0] for k, b in ecp5.NEXTPNR_BUCKET.items()}
            result = {"routed": False, "seed": seed, "fmax_mhz": None, "used": used, "critical_path": None,
                      "overused_wires": error.overused_wires, "router_iterations": error.iterations,
                      "message": str(error), "pnr_seconds": error.seconds, "key": key}
            cache.store(key, result, cache_dir)
            _progress(f"{label}: {_outcome(result)}")
            return {**result, "cached": False}
        except NextpnrError as error:
            over = [(k, error.utilisation[b][0], error.utilisation[b][1]) for k, b in ecp5.NEXTPNR_BUCKET.items()
                    if b in error.utilisation and error.utilisation[b][0] > error.utilisation[b][1]]
            if over:
                return over
            raise
    result = {**read_report(report), "routed": True, "overused_wires": 0, "seed": seed, "pnr_seconds": round(wall, 3),
              "key": key}
    cache.store(key, result, cache_dir)
    _progress(f"{label}: {_outcome(result)} in {wall:.1f} s")
    return {**result, "cached": False}


def _outcome(run):
    if not run["routed"]:
        return f"not routed ({run['message']})"
    return _mhz(run["fmax_mhz"])


#: The batch of the iteration-time figures of an implemented array (``cycles_per_batch_n200``).
ITERATION_ROLLOUTS = 200


def iteration_figures(cfg, fmax_mhz, n=ITERATION_ROLLOUTS):
    """``cycles_per_batch_n200`` (cycles from start to the last cost of a batch of ``n`` rollouts, from
    the static schedule: :meth:`hw.rollout.timing.ArrayTiming.batch_cycles`, at the most alignment
    wait) and ``iteration_ms_n200`` (those cycles at ``fmax_mhz``; ``None`` without a clock), plus
    ``ii``. Both figures are ``None`` when NMAX < ``n``."""
    from hw.rollout.assemble import array_timing
    timing = array_timing(cfg)
    cycles = timing.batch_cycles(n) if cfg.max_rollouts >= n else None
    ms = round(cycles / (fmax_mhz * 1e3), 4) if cycles and fmax_mhz else None
    return {f"cycles_per_batch_n{n}": cycles, f"iteration_ms_n{n}": ms, "ii": timing.ii}


def implement(unit, device="ecp5-85", seeds=3, op=None, latency=None, pipelines=1, horizon=25, stage_size=1,
              max_rollouts=256, model="quadrotor", freq_mhz=DEFAULT_FREQ_MHZ, cache_dir=None, verilog_dir=None,
              use_cache=True, jobs=2, timeout_s=None, fold=None, router="router1", placer="heap",
              stall_iterations=STALL_ITERATIONS):
    """Check the request (:func:`check_request`), write the unit's Verilog, implement it (:func:`implement_design`).

    The Verilog goes to ``verilog_dir`` when given, else to a folder of this call's own under
    ``build/implement`` (removed at the end). The result also carries ``unit``, and ``op`` /
    ``latency`` for a core or the shape (``pipelines``, ``horizon``, ``stage_size``, ``max_rollouts``,
    ``model``, ``fold``: the budget as text or ``None``) otherwise; for the array,
    :func:`iteration_figures` at the median fmax.
    """
    check_router(router)
    check_placer(placer)
    check_stall(stall_iterations)
    device, latency = check_request(unit, device, seeds, op, latency, pipelines, horizon, stage_size, max_rollouts,
                                    model, freq_mhz, fold)
    shape = {"pipelines": pipelines, "horizon": horizon, "stage_size": stage_size, "max_rollouts": max_rollouts,
             "model": model}
    if verilog_dir is None:
        IMPLEMENT_DIR.mkdir(parents=True, exist_ok=True)
    own = verilog_dir is None
    with tempfile.TemporaryDirectory(prefix="verilog-", dir=IMPLEMENT_DIR) if own else nullcontext(verilog_dir) as out_dir:
        files, top, steps = unit_verilog(unit, out_dir, op, latency, **shape, fold=fold)
        result = implement_design(files, top, device, seeds, freq_mhz, cache_dir, use_cache, steps, jobs, timeout_s,
                                  router, placer, stall_iterations)
    what = {"op": op, "latency": latency} if unit == "core" else {**shape, "fold": None if fold is None else str(fold)}
    if unit == "array":
        from hw.config import ArrayConfig
        result.update(iteration_figures(ArrayConfig(**shape, fold=fold), result.get("fmax_mhz")))
    return {"unit": unit, **what, **result}
