"""`seafuse.process` against `seafuse process` on the same recorded 7k file."""

import json

import numpy as np
import plyfile
import pytest

import seafuse
from conftest import seafuse_cli


def cli_process(tmp_path, dive, *more):
    out = tmp_path / "soundings.ply"
    run = seafuse_cli("process", "--sonar", str(dive / "sonar.s7k"), "--out", str(out), "--json", *more)
    assert run.returncode == 0, run.stdout + run.stderr
    return json.loads(run.stdout), plyfile.PlyData.read(str(out))["vertex"]


def assert_same_soundings(columns, ply):
    # The PLY holds the positions as float64 and the attributes at their own
    # widths, so equality here is bit for bit.
    assert len(columns["ping"]) == len(ply["x"]) > 0
    assert np.array_equal(columns["easting"], ply["x"])
    assert np.array_equal(columns["northing"], ply["y"])
    assert np.array_equal(-columns["depth"], ply["z"])
    for name in ("ping", "beam", "flags", "uncertainty"):
        assert columns[name].dtype == ply[name].dtype, name
        assert np.array_equal(columns[name], ply[name]), name


@pytest.mark.parametrize("with_nav", [False, True], ids=["7k-navigation", "ins.nmea"])
def test_soundings_match_the_cli(tmp_path, dive, with_nav):
    nav = [dive / "ins.nmea"] if with_nav else []
    more = ["--nav", *map(str, nav)] if nav else []
    summary, ply = cli_process(tmp_path, dive, *more)
    got = seafuse.process(dive / "sonar.s7k", nav=nav)
    assert_same_soundings(got.columns, ply)
    assert got.summary["pings"] == summary["pings"]
    assert got.summary["no_nav_pings"] == summary["no_nav_pings"]
    assert got.summary["nav_samples"] == summary["nav_samples"] > 0
    assert len(got.columns["ping"]) == summary["soundings"]
    assert int((got.columns["flags"] == 0).sum()) == summary["accepted"]
    times = got.columns["time_utc_ns"]
    assert times.min() == summary["first_ping_utc_ns"] and times.max() == summary["last_ping_utc_ns"]
    assert got.summary["utm_zone"] == 33


def test_accepted_only_matches_the_cli(tmp_path, dive):
    summary, ply = cli_process(tmp_path, dive, "--accepted-only")
    got = seafuse.process(dive / "sonar.s7k", accepted_only=True)
    assert_same_soundings(got.columns, ply)
    assert not got.columns["flags"].any()


def test_every_attribute_is_a_column_and_a_field(dive):
    got = seafuse.process(dive / "sonar.s7k")
    n = len(got.columns["ping"])
    assert all(len(a) == n and a.ndim == 1 for a in got.columns.values())
    # The arrays own the library's vectors: nothing was copied into them.
    assert all(a.flags.c_contiguous and a.base is not None for a in got.columns.values())
    table = got.structured()
    assert table.dtype.names == tuple(got.columns)
    for name, column in got.columns.items():
        assert np.array_equal(table[name], column, equal_nan=column.dtype.kind == "f"), name
    assert table["angle"].dtype == np.float32 and table["time_utc_ns"].dtype == np.int64


def test_a_missing_file_is_an_input_error_naming_it(tmp_path, dive):
    missing = tmp_path / "no_such.s7k"
    with pytest.raises(seafuse.InputError) as e:
        seafuse.process(missing)
    assert e.value.path == str(missing)
    with pytest.raises(seafuse.InputError, match="no_such.nmea"):
        seafuse.process(dive / "sonar.s7k", nav=[tmp_path / "no_such.nmea"])


def test_a_bad_config_is_an_input_error_naming_it(tmp_path, dive):
    config = tmp_path / "bad.toml"
    config.write_text("[filters\n")
    with pytest.raises(seafuse.InputError) as e:
        seafuse.process(dive / "sonar.s7k", config=config)
    assert e.value.path == str(config)
