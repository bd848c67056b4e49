"""A campaign's runs: the grid (``--grid KEY=V1,V2,...``), the seeds, the variants, one :class:`RunSpec` each.

Every run is resolved here, on the client, before any worker starts: the scenario is loaded with the
run's overrides and validated, the randomized variant drawn, so an unknown key or a bad value fails
at once and names itself. A run's identity is a hash of what it flies (the resolved scenario values
that differ from their defaults, the variant, the engine): the same command run again finds the same
ids and skips finished runs, and a changed scenario file gives new ids rather than mixing old results
in. Values at their default are left out so that a field added later, whose default flies as before,
keeps the ids (and the results) of the campaigns flown before it.
"""

import hashlib
import itertools
import json
from dataclasses import dataclass

from host.scenario import FIELDS, Scenario, field_default, load_scenario, parse_overrides

from .variants import RANDOMIZABLE, draw_variant

__all__ = ["RunSpec", "parse_grid", "split_values", "expand_runs", "SEED_KEYS"]

#: Keys a sweep sets itself from its seed (seed k flies MPPI seed k and plant disturbance seed k).
SEED_KEYS = ("seed", "plant.disturbance_seed")


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop flight of a campaign.

    Attributes
    ----------
    run_id : file-safe name, ``<scenario>-s<seed>-<hash>``; ``OUT/runs/<run_id>.json``.
    cell_id : hash shared by the runs of one grid cell (all but the seed equal).
    cell : JSON-ready description of the cell: scenario, engine, randomize, params (the ``--set`` and
        ``--grid`` values of this cell, as given).
    seed : the run's seed (MPPI sampler, plant disturbances and the variant draw).
    variant : the drawn scenario fields of a randomized run (empty when not randomized).
    scenario : the resolved :class:`host.scenario.Scenario` to fly (variant applied).
    """

    run_id: str
    cell_id: str
    cell: dict
    seed: int
    variant: dict
    scenario: Scenario


def split_values(text):
    """``"50,100,[0.1,0.2,0.3]"`` -> ``["50", "100", "[0.1,0.2,0.3]"]``: commas outside brackets and quotes."""
    items, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
            if depth < 0:
                raise ValueError(f"unbalanced ']' in {text!r}")
        elif ch == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    if depth or quote:
        raise ValueError(f"unbalanced brackets or quotes in {text!r}")
    items.append(text[start:])
    return items


def parse_grid(items):
    """``["KEY=V1,V2,...", ...]`` -> ``{key: [value, ...]}`` (values parsed as ``--set`` values).

    ``ValueError`` naming the item for a missing ``=``, an empty value, a repeated key or a key that
    is not a scenario field.
    """
    grid = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise ValueError(f"--grid {item!r}: expected KEY=V1,V2,...")
        try:
            values = split_values(text)
        except ValueError as error:
            raise ValueError(f"--grid {item!r}: {error}") from None
        if any(not v.strip() for v in values):
            raise ValueError(f"--grid {item!r}: empty value in the list")
        _check_key(key, "--grid")
        if key in grid:
            raise ValueError(f"--grid {key}: given twice")
        try:
            grid[key] = [parse_overrides([f"{key}={v}"])[key] for v in values]
        except ValueError as error:
            raise ValueError(f"--grid {item!r}: {error}") from None
    return grid


def _check_key(key, option):
    if key not in FIELDS:
        raise ValueError(f"{option} {key}: unknown scenario field; known fields: {', '.join(FIELDS)}")
    if key in SEED_KEYS:
        raise ValueError(f"{option} {key}: set by the sweep from --seeds (run k flies seed k)")


def _digest(obj, n=10):
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:n]


def expand_runs(scenarios, seeds, grid=None, overrides=None, randomize=(), engine="golden"):
    """Every run of the campaign, in order (scenario, grid cell, seed); all validated.

    Parameters
    ----------
    scenarios : scenario names or files.
    seeds : iterable of seeds (``--seeds K``: 1..K).
    grid : ``{key: [values]}`` from :func:`parse_grid`; the cells are its Cartesian product.
    overrides : ``{key: value}`` applied to every run (``--set``).
    randomize : what to randomize, a subset of :data:`host.sweep.variants.RANDOMIZABLE`.
    engine : rollout engine name, part of the run's identity.
    """
    grid = dict(grid or {})
    overrides = dict(overrides or {})
    for key in overrides:
        _check_key(key, "--set")
    both = sorted(set(grid) & set(overrides))
    if both:
        raise ValueError(f"{', '.join(both)} given both in --grid and --set")
    randomize = tuple(sorted(set(randomize)))
    for what in randomize:
        if what not in RANDOMIZABLE:
            raise ValueError(f"--randomize {what!r}: expected one of {', '.join(RANDOMIZABLE)}")
    seeds = list(seeds)
    if not seeds:
        raise ValueError("no seeds: --seeds must be >= 1")
    runs = []
    keys = list(grid)
    for name in scenarios:
        for combo in itertools.product(*(grid[k] for k in keys)):
            params = {**overrides, **dict(zip(keys, combo))}
            cell = None
            for seed in seeds:
                seeded = {**params, "seed": seed, "plant.disturbance_seed": seed}
                base = load_scenario(name, seeded)
                variant = draw_variant(base, randomize, seed)
                scenario = load_scenario(name, {**seeded, **variant}) if variant else base
                unseeded = {k: v for k, v in base.values.items()
                            if k not in SEED_KEYS and v != field_default(k)}
                cell_id = _digest({"values": unseeded, "randomize": randomize, "engine": engine})
                if cell is None:
                    cell = {"scenario": base.name, "engine": engine, "randomize": list(randomize),
                            "params": {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}}
                run_id = f"{base.name}-s{seed:03d}-{cell_id}"
                runs.append(RunSpec(run_id=run_id, cell_id=cell_id, cell=cell, seed=seed,
                                    variant={k: list(v) for k, v in variant.items()}, scenario=scenario))
    return runs
