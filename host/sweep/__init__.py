"""Monte-Carlo campaigns: many closed-loop flights over seeds, a grid of settings and randomized
variants, executed on ``dask.distributed`` (``mppi-accel sweep``).

- :mod:`.grid`: the runs of a campaign (grid, seeds, identities), validated on the client.
- :mod:`.variants`: randomized targets and obstacles, seeded.
- :mod:`.worker`: one run on a worker (fly, score); the success criteria.
- :mod:`.executor`: the Dask client (LocalCluster or a scheduler), fan-out, atomic run files, retries.
- :mod:`.summary`: per-cell statistics, ``summary.json``, ``summary.md``, ``success.png``.
"""

from .executor import open_client, run_campaign
from .grid import RunSpec, expand_runs, parse_grid
from .summary import write_summary
from .worker import is_success

__all__ = ["RunSpec", "expand_runs", "parse_grid", "open_client", "run_campaign", "write_summary", "is_success"]
