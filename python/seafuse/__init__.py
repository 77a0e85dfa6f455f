"""seafuse from Python: registration of multibeam soundings against a
photogrammetry model, the processing chain of recorded sonar files, and the
reader of seafuse MCAP logs.

Every call runs the same library code as the ``seafuse`` command line, so a
script gets the figures ``seafuse register --json`` prints, bit for bit, and
every call that does real work releases the GIL (threads and Dask workers
run side by side). Errors are the classes of :mod:`seafuse.errors`.
"""

import os
from typing import Any, Dict, Iterable, NamedTuple, Optional, Union

import numpy as np

from . import _seafuse
from ._seafuse import Messages, RegistrationResult
from .errors import Error, InputError, NoResultError, SettingsError

__all__ = [
    "register",
    "RegistrationResult",
    "process",
    "Processed",
    "read_log",
    "Log",
    "Messages",
    "Error",
    "InputError",
    "SettingsError",
    "NoResultError",
]

PathOrPoints = Union[str, "os.PathLike[str]", np.ndarray, Any]
PathLike = Union[str, "os.PathLike[str]"]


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


class Processed(NamedTuple):
    """What :func:`process` gives: the soundings as columns and a summary.

    ``columns`` maps each per-sounding attribute to a 1-D numpy array, all
    of one length, in ping order: ``ping`` (uint32), ``beam`` (uint16),
    ``time_utc_ns`` (int64, the ping's UTC), ``easting``, ``northing``,
    ``depth`` (float64, metres; depth positive down, so the ``.xyz`` z is
    ``-depth``), ``angle`` (float32, radians, positive to starboard),
    ``range``, ``across``, ``along``, ``below_sonar`` (float32, metres),
    ``quality`` (uint32, as the sonar reported it), ``uncertainty``
    (float32, metres, 1 sigma vertical) and ``flags`` (uint16, 0 =
    accepted, else the bits of the filters that rejected it). The arrays
    are the library's own vectors, handed over without a copy.

    ``summary`` holds ``pings``, ``swaths``, ``no_nav_pings``,
    ``nav_samples`` and ``utm_zone`` (negative: southern hemisphere).
    """

    columns: Dict[str, np.ndarray]
    summary: Dict[str, Any]

    def structured(self) -> np.ndarray:
        """The columns as one numpy structured array (one copy)."""
        names = list(self.columns)
        dtype = [(n, self.columns[n].dtype) for n in names]
        out = np.empty(len(self.columns["ping"]), dtype=dtype)
        for n in names:
            out[n] = self.columns[n]
        return out


def process(
    sonar: PathLike,
    nav: Iterable[PathLike] = (),
    config: Optional[PathLike] = None,
    accepted_only: bool = False,
) -> Processed:
    """Runs a recorded sonar file (``.s7k``) and its navigation files
    through the pipeline ``seafuse process`` runs: the same soundings, the
    same filters, the same figures.

    ``nav`` are NMEA logs, PD0 or PD6 files (each named by its file stem
    for ``[time.offset_s]``); without any, the navigation records inside
    the 7k stream are used. ``config`` is a seafused TOML (mounting,
    filters, ...); without it the MB2250-on-Gavia defaults apply.
    ``accepted_only`` leaves out the soundings a filter flagged.

    Returns a :class:`Processed`: ``columns`` (name → numpy array),
    ``summary``, and ``structured()`` for one structured array.

    Raises :class:`InputError` for a file or configuration that cannot be
    read, :class:`SettingsError` for a configuration the pipeline refuses.
    """
    nav_paths = [os.fspath(p) for p in nav]
    config_path = None if config is None else os.fspath(config)
    columns, summary = _seafuse.process(os.fspath(sonar), nav_paths, config_path, accepted_only)
    return Processed(columns, summary)


class Log:
    """A seafuse MCAP log opened by :func:`read_log`. Each method walks one
    topic from the start of the file, one message at a time (a log of any
    length fits), each message a dict:

    - ``swaths()``: ``ping``, ``time_utc_ns``, ``utm_zone``, ``pose``
      (easting, northing, depth, roll, pitch, heading) and ``soundings``,
      the columns :class:`Processed` describes;
    - ``poses()``: ``time_utc_ns``, ``utm_zone``, ``easting``,
      ``northing``, ``depth``, ``altitude``, ``roll``, ``pitch``,
      ``heading``;
    - ``corrections()``: the on-board tracker's updates: ``time_utc_ns``,
      ``state``, ``accepted``, ``reason``, ``transform`` (4×4),
      ``fitness``, ``inlier_rmse``, ``correspondences``;
    - ``health()``: ``topic`` and ``snapshot`` (JSON values): the
      service's periodic health snapshots (``/health``) and the acoustic
      modem summaries (``/health/modem``). A replayed log has only the
      latter: snapshots run on host time, which a replay does not log.

    Every message also has ``log_time_ns``. A damaged file raises
    :class:`InputError` naming it, at the message where the damage is.
    """

    def __init__(self, path: PathLike) -> None:
        self.path = os.fspath(path)
        # Opened once here so a missing file fails at read_log, not at the
        # first topic walked.
        Messages(self.path, "swaths")

    def _topic(self, topic: str) -> Messages:
        return Messages(self.path, topic)

    def swaths(self) -> Messages:
        return self._topic("swaths")

    def poses(self) -> Messages:
        return self._topic("poses")

    def corrections(self) -> Messages:
        return self._topic("corrections")

    def health(self) -> Messages:
        return self._topic("health")

    def __repr__(self) -> str:
        return f"seafuse.Log({self.path!r})"


def read_log(path: PathLike) -> Log:
    """Opens a seafuse MCAP log (the service's processed log, or a raw
    one) for reading by topic; see :class:`Log`."""
    return Log(path)
