"""Synthesis of the rollout array: P pipelines of K stages of size S (horizon H = K * S).

The array's RTL comes from :func:`hw.rollout.emit.write_array` (hierarchical Verilog, each distinct
module once). ``"per-module"`` (default) synthesises each distinct module once with its submodules
black-boxed and multiplies by instance counts (:func:`hw.synth.hierarchy.units_from_hierarchy`), which
keeps a 14-pipeline array tractable for the WebAssembly Yosys; ``"flat"`` synthesises the whole top.
"""

from pathlib import Path

from .flow import MODES, SynthUnit, synthesize
from .hierarchy import units_from_hierarchy

__all__ = ["ARRAY_VERILOG_DIR", "check_shape", "synth_array"]

#: Where each array configuration's Verilog is written for synthesis.
ARRAY_VERILOG_DIR = Path(__file__).resolve().parents[2] / "build" / "synth" / "verilog"


def check_shape(pipelines, horizon, stage_size, max_rollouts=None, fold=None):
    """Check an array shape with :class:`hw.config.ArrayConfig` (the one validation; ``fold`` a
    :class:`hw.config.Fold` or ``None``); return the number of stages per pipeline ``K = horizon / stage_size``.

    Raises
    ------
    ValueError
        A value is not a positive integer, ``stage_size`` does not divide ``horizon``, or the fold
        budget lacks a unit kind the model needs.
    """
    from hw.config import ArrayConfig
    kwargs = {} if max_rollouts is None else {"max_rollouts": max_rollouts}
    return ArrayConfig(pipelines=pipelines, horizon=horizon, stage_size=stage_size, fold=fold, **kwargs).stages


def _write_array(pipelines, horizon, stage_size, max_rollouts, out_dir, fold=None):
    from hw.config import ArrayConfig
    from hw.rollout.emit import write_array
    kwargs = {"pipelines": pipelines, "horizon": horizon, "stage_size": stage_size, "fold": fold}
    if max_rollouts is not None:
        kwargs["max_rollouts"] = max_rollouts
    config = ArrayConfig(**kwargs)
    files, top = write_array(config, out_dir)
    return [Path(f) for f in ([files] if isinstance(files, (str, Path)) else files)], top, config


def synth_array(pipelines, horizon, stage_size, max_rollouts=None, mode="per-module", jobs=2, cache_dir=None,
                verilog_dir=None, units=None, fold=None):
    """Synthesise one array configuration.

    Parameters
    ----------
    pipelines, horizon, stage_size : int
        P, H, S (checked first; S must divide H).
    max_rollouts : int or None
        N, passed to ``ArrayConfig`` when given (else its default, which the result reports).
    mode : {"per-module", "flat"}
    units : callable or None
        ``units(files, top) -> list of SynthUnit`` for per-module mode (default: read the hierarchy
        from the Verilog), e.g. a module list with instance counts provided by the array's emitter.
    fold : :class:`hw.config.Fold` or None
        Fold the datapaths on this budget (default: spatial).

    Returns
    -------
    dict
        :func:`hw.synth.synthesize`'s result plus ``pipelines``, ``horizon``, ``stage_size``,
        ``stages`` (K), ``max_rollouts`` (the N used), ``fold`` (the budget as text, or ``None``) and
        ``rollouts_per_cycle`` (:attr:`hw.rollout.timing.ArrayTiming.rollouts_per_cycle`: P / S
        spatial, P / (S x II) folded, II in ``ii``).
    """
    stages = check_shape(pipelines, horizon, stage_size, max_rollouts, fold)
    if mode not in MODES:
        raise ValueError(f"Synthesis mode must be one of {', '.join(MODES)}, not {mode!r}")
    name = f"array_p{pipelines}_h{horizon}_s{stage_size}" + (f"_n{max_rollouts}" if max_rollouts else "")
    name += f"_{fold.tag}" if fold is not None else ""
    out_dir = Path(verilog_dir or ARRAY_VERILOG_DIR) / name
    files, top, config = _write_array(pipelines, horizon, stage_size, max_rollouts, out_dir, fold)
    max_rollouts = config.max_rollouts
    if mode == "flat":
        plan = [SynthUnit(tuple(files), top)]
    else:
        plan = (units or units_from_hierarchy)(files, top)
    result = synthesize(plan, mode=mode, jobs=jobs, cache_dir=cache_dir)
    from hw.rollout.assemble import array_timing
    timing = array_timing(config)
    return {**result, "top": top, "pipelines": pipelines, "horizon": horizon, "stage_size": stage_size,
            "stages": stages, "max_rollouts": max_rollouts, "fold": None if fold is None else str(fold),
            "ii": timing.ii, "rollouts_per_cycle": timing.rollouts_per_cycle}
