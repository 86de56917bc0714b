"""surfront: surface-frontier exploration engine, from Python.

numpy in, numpy out::

    import surfront
    m = surfront.load_map("geb079.bt")          # Map: resolution, bounds, counts, occupied()/free()/exposed()
    f = m.frontiers(method="sf", params={"edges.theta_gap_rad": 0.5})   # Frontiers: p, n, s, f_grad, ...
    hit, end = m.cast_rays(origins, directions, max_range=3.5)          # OcTree::castRay, batched
    views = m.next_best_view(pose=(x, y, z, yaw))                       # the `surfront nbv --json` dict
    mission = surfront.explore(world="tiny")                            # summary, trajectory, final_map

Errors: OSError (unreadable files, with .filename), ValueError (bad shapes, dtypes, NaN, parameters),
surfront.LimitError (the memory budget), surfront.Error (other engine errors).
"""

from ._surfront import (  # noqa: F401
    Error,
    Frontiers,
    LimitError,
    LiveMap,
    Map,
    Mission,
    builtin_worlds,
    explore,
    load_map,
    mission_params,
    nbv_params,
    pipeline_params,
    set_num_threads,
)
from ._surfront import _cxx_cast_rays_seconds, _octomap_cast_rays_file  # noqa: F401  (tests, benchmarks)

__version__ = "0.1.0"

__all__ = [
    "Error",
    "Frontiers",
    "LimitError",
    "LiveMap",
    "Map",
    "Mission",
    "builtin_worlds",
    "explore",
    "load_map",
    "mission_params",
    "nbv_params",
    "pipeline_params",
    "set_num_threads",
]
