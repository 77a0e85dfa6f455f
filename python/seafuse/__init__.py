"""seafuse from Python: registration of multibeam soundings against a
photogrammetry model, the processing chain of recorded sonar files, and the
reader of seafuse MCAP logs.

Every call runs the same library code as the ``seafuse`` command line, so a
script gets the figures ``seafuse register --json`` prints, bit for bit, and
every call that does real work releases the GIL (threads and Dask workers
run side by side). Errors are the classes of :mod:`seafuse.errors`.
"""

import os
from typing import Any, Union

import numpy as np

from . import _seafuse
from ._seafuse import RegistrationResult
from .errors import Error, InputError, NoResultError, SettingsError

__all__ = [
    "register",
    "RegistrationResult",
    "Error",
    "InputError",
    "SettingsError",
    "NoResultError",
]

PathOrPoints = Union[str, "os.PathLike[str]", np.ndarray, Any]


def _cloud(value: PathOrPoints, what: str) -> Any:
    """A path as it is; anything else as a C-ordered (N, 3) float64 array
    (no copy when it already is one)."""
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value)
    points = np.ascontiguousarray(value, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise SettingsError(f"{what}: expected an (N, 3) array, got shape {points.shape}")
    return points


def register(model: PathOrPoints, soundings: PathOrPoints, **options: Any) -> RegistrationResult:
    """Registers soundings against a photogrammetry model, with no initial
    alignment and no tuning; the same input always gives the same answer.

    ``model`` and ``soundings`` are (N, 3) and (M, 3) arrays (easting,
    northing, z up) or paths of PLY, XYZ/TXT or LAS/LAZ files.

    Options, as the flags of ``seafuse register`` without the dashes:
    ``initial`` (4×4 array: refine from it instead of searching),
    ``config`` (a seafused TOML whose ``[registration]`` is the base),
    ``voxel``, ``coarse_cell``, ``yaw_step``, ``estimate_scale``,
    ``min_fitness``, ``min_overlap``, ``coarse`` ("auto", "gravity",
    "global"), ``max_tilt``, ``global_voxel``, ``global_iterations``,
    ``seed``, ``placement_origin`` ((E, N) or (E, N, Z)),
    ``placement_heading``, ``placement_scale``.

    Returns a :class:`RegistrationResult`: ``transform`` (4×4, soundings →
    model), ``fitness``, ``inlier_rmse``, ``rmse``, ``mean_distance``,
    ``std_distance``, ``correspondences``, ``converged``, ``degenerate``,
    and ``to_json()`` with every figure of ``seafuse register --json``.

    Raises :class:`InputError` for a file that cannot be read,
    :class:`SettingsError` for a bad option, :class:`NoResultError` when
    the soundings do not fit the model.
    """
    if "initial" in options and options["initial"] is not None:
        options["initial"] = np.ascontiguousarray(options["initial"], dtype=np.float64)
    if "config" in options and options["config"] is not None:
        options["config"] = os.fspath(options["config"])
    try:
        return _seafuse.register(_cloud(model, "model"), _cloud(soundings, "soundings"), **options)
    except TypeError as e:
        raise SettingsError(f"register: {e}") from None
