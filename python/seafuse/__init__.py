"""seafuse from Python: registration of multibeam soundings against a
photogrammetry model, the processing chain of recorded sonar files, the
reader of seafuse MCAP logs, the gridded surface and the fused cloud's
export.

Every call runs the same library code as the ``seafuse`` command line, so a
script gets the figures ``seafuse register --json`` prints, bit for bit, and
every call that does real work releases the GIL (threads and Dask workers
run side by side). Errors are the classes of :mod:`seafuse.errors`.
"""

import os
from typing import Any, Dict, Iterable, List, NamedTuple, Optional, Sequence, Union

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
    "grid",
    "Surface",
    "export",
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


class Surface(NamedTuple):
    """What :func:`grid` gives: the surface's bands and its figures.

    ``bands`` maps each band of the GeoTIFF ``seafuse grid`` writes to a
    (rows, columns) float32 array, north row first (row 0 is the northern
    edge, column 0 the western), NaN where a cell has no sounding:
    ``elevation`` (m, positive up), ``uncertainty`` (m, 1 sigma),
    ``soundings`` (count), ``tvu`` (S-44 TVU at 95 %, m) and ``order``
    (the strictest S-44 order met: 1 Exclusive, 2 Special, 3 1a/1b, 4
    order 2, 0 none).

    ``summary`` holds the figures of ``seafuse grid --json`` (``epsg``,
    ``cell_m``, ``columns``, ``rows``, ``cells``, ``soundings``,
    ``skipped``, ``grid_bytes``, ``model_difference``, ``s44``: per order
    ``order``, ``a_m``, ``b``, ``cells_meeting``, ``fraction``;
    ``seconds``, ``notes``, ``out``) and ``top_left``, the easting and
    northing of the north-west corner of pixel (0, 0).
    """

    bands: Dict[str, np.ndarray]
    summary: Dict[str, Any]

    @property
    def s44(self) -> List[Dict[str, Any]]:
        """Per S-44 order, the cells meeting it (``summary["s44"]``)."""
        return self.summary["s44"]


GridInput = Union[PathLike, np.ndarray, Processed, Dict[str, np.ndarray]]


def _is_path(value: Any) -> bool:
    return isinstance(value, (str, os.PathLike))


def _sounding_rows(value: Any) -> np.ndarray:
    """Soundings from numpy as the (N, 5) rows the native half takes:
    easting, northing, elevation (m, up), uncertainty (m, 1 sigma), flags."""
    if isinstance(value, Processed):
        value = value.columns
    if isinstance(value, dict):
        missing = [k for k in ("easting", "northing", "depth", "uncertainty") if k not in value]
        if missing:
            raise SettingsError(f"grid: soundings columns lack {', '.join(missing)}")
        n = len(value["easting"])
        flags = value.get("flags", np.zeros(n))
        depth = np.asarray(value["depth"], dtype=np.float64)
        columns = [value["easting"], value["northing"], -depth, value["uncertainty"], flags]
        try:
            return np.column_stack([np.asarray(c, dtype=np.float64) for c in columns])
        except ValueError as e:
            raise SettingsError(f"grid: soundings columns: {e}") from None
    rows = np.asarray(value, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] not in (4, 5):
        raise SettingsError(f"grid: expected an (N, 4) or (N, 5) array, got shape {rows.shape}")
    if rows.shape[1] == 4:
        rows = np.column_stack([rows, np.zeros(len(rows))])
    return rows


def grid(
    inputs: Union[GridInput, Sequence[GridInput]],
    cell: float = 0.25,
    epsg: Optional[int] = None,
    soundings: str = "corrected",
    out: Optional[PathLike] = None,
    model: Optional[PathLike] = None,
    model_to_utm: Optional[PathLike] = None,
) -> Surface:
    """Grids soundings into the surface ``seafuse grid`` makes: a depth
    estimate per cell with its uncertainty, count, S-44 TVU and order, the
    same cells and figures as the command for the same input.

    ``inputs`` is one input or a list of them, each a processed log (an
    MCAP file, its rotated files or its directory), a sounding file with an
    ``uncertainty`` attribute (what ``seafuse export`` writes: .las, .laz,
    .ply, .xyz; flagged soundings and photogrammetry points in it are left
    out), or soundings in numpy: :class:`Processed` or its ``columns`` (or a
    :meth:`Log.swaths` message's ``soundings``; flagged ones are left out),
    or an (N, 4) array of easting, northing, elevation (m, positive up) and
    uncertainty (m, 1 sigma), optionally a fifth column of flags.

    ``cell`` is the cell size (m). ``epsg`` is the UTM zone's EPSG code,
    needed when no log is among the inputs (logs carry their zone; a
    different ``epsg`` is refused). ``soundings`` is ``"corrected"`` (the
    logs' soundings moved by their on-board registration, as the command
    does by default) or ``"raw"`` (as navigated). ``out``: also write the
    GeoTIFF there, byte for byte the file ``seafuse grid --out`` writes.
    ``model`` (a photogrammetry model file) adds the ``difference`` band:
    the surface minus the model's top in each cell (m, positive above),
    the model placed by ``model_to_utm`` (a 4×4 matrix file) or, without
    it, as ``seafuse grid --model`` places it.

    Returns a :class:`Surface` (``bands``, ``summary``, ``s44``).

    Raises :class:`InputError` for a file that cannot be read, a damaged
    log or a sounding file without ``uncertainty``; :class:`SettingsError`
    for a bad cell size, kind of soundings, array shape or EPSG code;
    :class:`NoResultError` when no accepted sounding lands in a cell.
    """
    if soundings not in ("corrected", "raw"):
        raise SettingsError(f"grid: soundings: expected 'corrected' or 'raw', got {soundings!r}")
    # Processed is a tuple too, but one input, not a list of them.
    single = _is_path(inputs) or isinstance(inputs, Processed)
    items = [inputs] if single or not isinstance(inputs, (list, tuple)) else list(inputs)
    logs, files, arrays = [], [], []
    for item in items:
        if _is_path(item):
            path = os.fspath(item)
            if os.path.isdir(path) or path.lower().endswith(".mcap"):
                logs.append(path)
            else:
                files.append(path)
        else:
            arrays.append(_sounding_rows(item))
    points = np.ascontiguousarray(np.concatenate(arrays)) if arrays else None
    try:
        bands, summary = _seafuse.grid(
            logs,
            files,
            points,
            cell=float(cell),
            epsg=None if epsg is None else int(epsg),
            corrected=soundings == "corrected",
            model=None if model is None else os.fspath(model),
            model_to_utm=None if model_to_utm is None else os.fspath(model_to_utm),
            out=None if out is None else os.fspath(out),
        )
    except OverflowError as e:
        raise SettingsError(f"grid: {e}") from None
    return Surface(bands, summary)


def export(
    log: Union[PathLike, Sequence[PathLike]],
    out: Union[PathLike, Sequence[PathLike]],
    model: Optional[PathLike] = None,
    model_to_utm: Optional[PathLike] = None,
    config: Optional[PathLike] = None,
    soundings: str = "corrected",
    accepted_only: bool = False,
    source: str = "all",
) -> Dict[str, Any]:
    """Writes the fused cloud ``seafuse export`` writes: the log's
    soundings (corrected by the on-board registration where it had a
    correction) and the photogrammetry model in one frame on the UTM grid,
    by the command's own code, so each file is the command's byte for byte.

    ``log`` is the processed log: its file, its rotated files or its
    directory. ``out`` is one path or several (one pass writes them all);
    the format follows the extension: ``.las``, ``.laz``, ``.ply``,
    ``.xyz``. The other keywords are the command's flags: ``model``
    (PLY, XYZ/TXT, LAS/LAZ), ``model_to_utm`` (a 4×4 placement file),
    ``config`` (the seafused TOML the log was recorded with; the command's
    default ``/etc/seafuse/seafused.toml`` when not given), ``soundings``
    (``"corrected"`` or ``"raw"``), ``accepted_only`` and ``source``
    (``"all"``, ``"multibeam"`` or ``"photogrammetry"``; without a model,
    give ``"multibeam"``). Messages name the command's flags.

    Returns the figures of ``seafuse export --json``: ``out``, ``epsg``,
    ``points``, ``multibeam``, ``photogrammetry``, ``corrected``,
    ``matched``, ``corrections_accepted``, ``notes``, ``write_seconds``,
    ``prepare_seconds``.

    Raises :class:`InputError` for a log, model or output that cannot be
    read or written, :class:`SettingsError` for a bad value or a missing
    model, :class:`NoResultError` when a local model cannot be placed.
    """
    logs = [log] if _is_path(log) else list(log)
    outs = [out] if _is_path(out) else list(out)
    argv = []
    for o in outs:
        argv += ["--out", os.fspath(o)]
    for flag, value in (("--model", model), ("--model-to-utm", model_to_utm), ("--config", config)):
        if value is not None:
            argv += [flag, os.fspath(value)]
    argv += ["--soundings", str(soundings), "--source", str(source)]
    if accepted_only:
        argv.append("--accepted-only")
    # After `--`, so a log named like a flag is still a log.
    argv += ["--", *(os.fspath(p) for p in logs)]
    return _seafuse.export(argv)
