"""Type stubs of the native module (daemon/python)."""

from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Cloud = Union[str, npt.NDArray[np.float64]]

class RegistrationResult:
    """What ``register`` found: the transform and the CLI's figures."""

    @property
    def transform(self) -> npt.NDArray[np.float64]:
        """Soundings → model, 4×4 row-major."""
    @property
    def fitness(self) -> float: ...
    @property
    def inlier_rmse(self) -> float: ...
    @property
    def rmse(self) -> float: ...
    @property
    def mean_distance(self) -> float: ...
    @property
    def std_distance(self) -> float: ...
    @property
    def correspondences(self) -> int: ...
    @property
    def overlapping(self) -> int: ...
    @property
    def converged(self) -> bool: ...
    @property
    def degenerate(self) -> List[str]: ...
    @property
    def scale(self) -> float: ...
    @property
    def voxel(self) -> float: ...
    def to_json(self) -> str:
        """Every figure as ``seafuse register --json`` prints it (without ``ok``)."""

def register(
    model: _Cloud,
    soundings: _Cloud,
    *,
    initial: Optional[npt.NDArray[np.float64]] = ...,
    config: Optional[str] = ...,
    voxel: Optional[float] = ...,
    coarse_cell: Optional[float] = ...,
    yaw_step: Optional[float] = ...,
    estimate_scale: bool = ...,
    min_fitness: Optional[float] = ...,
    min_overlap: Optional[int] = ...,
    coarse: Optional[str] = ...,
    max_tilt: Optional[float] = ...,
    global_voxel: Optional[float] = ...,
    global_iterations: Optional[int] = ...,
    seed: Optional[int] = ...,
    placement_origin: Optional[Sequence[float]] = ...,
    placement_heading: Optional[float] = ...,
    placement_scale: Optional[float] = ...,
) -> RegistrationResult: ...

def process(
    sonar: str,
    nav: Sequence[str] = ...,
    config: Optional[str] = ...,
    accepted_only: bool = ...,
) -> Tuple[Dict[str, npt.NDArray[Any]], Dict[str, Any]]:
    """Soundings as columns (name → array) and the run's summary."""

class Messages(Iterator[Dict[str, Any]]):
    """One topic of a seafuse MCAP log: "swaths", "poses", "corrections" or "health"."""

    def __init__(self, path: str, topic: str) -> None: ...
    def __iter__(self) -> "Messages": ...
    def __next__(self) -> Dict[str, Any]: ...

def grid(
    logs: Sequence[str],
    files: Sequence[str],
    points: Optional[npt.NDArray[np.float64]] = ...,
    cell: float = ...,
    epsg: Optional[int] = ...,
    corrected: bool = ...,
    model: Optional[str] = ...,
    model_to_utm: Optional[str] = ...,
    out: Optional[str] = ...,
) -> Tuple[Dict[str, npt.NDArray[np.float32]], Dict[str, Any]]:
    """The surface's bands (name → (rows, columns) array) and its figures;
    ``points`` are (N, 5) rows of easting, northing, elevation, uncertainty, flags."""

def export(argv: Sequence[str]) -> Dict[str, Any]:
    """``seafuse export`` with these arguments (after ``export``); its ``--json`` summary."""
