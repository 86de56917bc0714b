"""Type stubs of the surfront Python module (the compiled surfront._surfront)."""

import os
from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, "os.PathLike[str]"]
Points = npt.ArrayLike  # (N, 3) float32 or float64 (integer arrays and sequences are converted)
Params = Mapping[str, Union[float, int, bool, str]]
F64 = npt.NDArray[np.float64]

class Error(RuntimeError):
    """Base of surfront's own errors (other than OSError and ValueError)."""

class LimitError(Error):
    """A request would exceed a resource limit (the memory budget, max_memory)."""

def load_map(path: PathLike, max_memory: Union[int, str] = ..., threaded: bool = True) -> Map:
    """Load an OctoMap .bt or .ot file. OSError for a bad file, LimitError beyond max_memory."""

class Map:
    """A voxel map: Unknown, Free and occupied voxels in 8^3 blocks."""

    @staticmethod
    def from_points(occupied: Points, free: Optional[Points] = None, resolution: float = 0.1) -> Map:
        """Voxels holding `free` points Free, those holding `occupied` points occupied."""
    @property
    def resolution(self) -> float: ...
    @property
    def bounds(self) -> Tuple[Tuple[float, float, float], Tuple[float, float, float]]: ...
    @property
    def counts(self) -> dict[str, int]: ...
    @property
    def occupied_count(self) -> int: ...
    @property
    def free_count(self) -> int: ...
    @property
    def exposed_count(self) -> int: ...
    @property
    def block_count(self) -> int: ...
    @property
    def tree_type(self) -> str: ...
    @property
    def load_ms(self) -> float: ...
    @property
    def convert_ms(self) -> float: ...
    def occupied(self) -> F64:
        """(N, 3) centres of the occupied voxels."""
    def free(self) -> F64:
        """(N, 3) centres of the Free voxels."""
    def exposed(self) -> F64:
        """(N, 3) centres of the exposed voxels."""
    def save(self, path: PathLike) -> None:
        """Write the map as a .bt file."""
    def frontiers(self, method: str = "sf", params: Optional[Params] = None, threaded: bool = True) -> Frontiers:
        """Surface ("sf") or free-space ("ff") frontiers; params keyed by the --set names."""
    def cast_rays(
        self,
        origins: Points,
        directions: Points,
        max_range: Union[float, npt.ArrayLike] = -1.0,
        ignore_unknown: bool = False,
        backend: str = "exact",
    ) -> Tuple[npt.NDArray[np.bool_], npt.NDArray[np.float32]]:
        """OcTree::castRay per ray: (hit (N,) bool, end (N, 3) float32); float32/float64 read in place."""
    def cast_ray(
        self, origin: Points, direction: Points, max_range: float = -1.0, ignore_unknown: bool = False
    ) -> Tuple[bool, Tuple[float, float, float]]:
        """One ray through ExactRayCaster::castRay."""
    def next_best_view(
        self,
        pose: Sequence[float],
        method: str = "sf",
        seed: int = 1,
        params: Optional[Params] = None,
        pipeline_params: Optional[Params] = None,
        threaded: bool = True,
    ) -> dict[str, Any]:
        """The `surfront nbv --json` dict, with numpy arrays for positions and the path."""
    def _octomap_cast_rays(
        self, origins: Points, directions: Points, max_range: Union[float, npt.ArrayLike] = -1.0,
        ignore_unknown: bool = False,
    ) -> Tuple[npt.NDArray[np.bool_], npt.NDArray[np.float32]]: ...

class Frontiers:
    """Frontier representatives (sf) or patches (ff) as aligned arrays."""

    method: str
    p: F64
    n: F64
    s: Optional[F64]
    f_grad: Optional[F64]
    length: Optional[F64]
    parent_length: Optional[F64]
    is_floor: Optional[npt.NDArray[np.bool_]]
    segment: Optional[npt.NDArray[np.int64]]
    nvx: Optional[npt.NDArray[np.int64]]
    stages: dict[str, float]
    stage_counts: dict[str, int]
    counts: dict[str, int]
    total_ms: float
    def __len__(self) -> int: ...
    def to_dict(self) -> dict[str, Any]:
        """The `surfront frontiers --out` JSON content."""
    def voxels(self, stage: str = "frontier") -> F64:
        """(M, 3) centres of a stage's voxels: exposed, edges, frontier, thinned."""
    def contours(self) -> list[F64]:
        """The contours as (K, 3) arrays of voxel centres."""

class Mission:
    """The result of explore()."""

    summary: dict[str, Any]
    trajectory: F64  # (M, 4): time_s, x, y, yaw
    distance: F64
    coverage: F64
    final_map: Map
    steps_csv: str
    trajectory_csv: str

def explore(
    world: str = "office",
    method: str = "sf",
    seed: int = 1,
    params: Optional[Params] = None,
    progress: Optional[Callable[[dict[str, Any]], Any]] = None,
    cache_dir: Optional[str] = None,
    threaded: bool = True,
) -> Mission:
    """One exploration mission in a simulated world, as `surfront explore`."""

class LiveMap:
    """A live robot's map with incrementally updated frontiers (method "sf" or "ff")."""

    def __init__(self, resolution: float = 0.1, params: Optional[Params] = None, method: str = "sf") -> None: ...
    @property
    def method(self) -> str: ...
    def insert_point_cloud(
        self, points: Points, origin: Points, max_range: float = -1.0, threaded: bool = True
    ) -> dict[str, Any]:
        """Insert a scan; returns the frontier update (added/removed stable ids, counts, ms)."""
    @property
    def map(self) -> Map: ...
    def frontiers(self) -> Frontiers: ...
    def representative_ids(self) -> npt.NDArray[np.uint64]: ...

def pipeline_params() -> list[dict[str, Any]]: ...
def nbv_params() -> list[dict[str, Any]]: ...
def mission_params() -> list[dict[str, Any]]: ...
def builtin_worlds() -> list[str]: ...
def set_num_threads(threads: int) -> None: ...
def _octomap_cast_rays_file(
    path: PathLike, origins: Points, directions: Points, max_range: Union[float, npt.ArrayLike] = -1.0,
    ignore_unknown: bool = False,
) -> Tuple[npt.NDArray[np.bool_], npt.NDArray[np.float32]]: ...
def _cxx_cast_rays_seconds(
    map: Map, origins: Points, directions: Points, max_range: Union[float, npt.ArrayLike] = -1.0,
    ignore_unknown: bool = False, backend: str = "exact", repeats: int = 3,
) -> float: ...
