"""`seafuse.grid` against `seafuse grid`: the same GeoTIFF byte for byte,
the same figures, bands that agree with those figures, and the documented
exception for each kind of bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

import seafuse
from conftest import seafuse_cli

# Figures that depend on the run, not on the surface.
RUN_ONLY = {"ok", "out", "seconds"}


@pytest.fixture(scope="module")
def processed(demo) -> Path:
    return Path(demo["processed_log"])


def cli_grid(tmp_path, *args):
    out = tmp_path / "cli.tif"
    run = seafuse_cli("grid", *map(str, args), "--out", str(out), "--json")
    assert run.returncode == 0, run.stderr
    return out, json.loads(run.stdout)


def assert_same_surface(tmp_path, cli_args, *inputs, **options):
    cli_tif, cli = cli_grid(tmp_path, *cli_args)
    py_tif = tmp_path / "py.tif"
    surface = seafuse.grid(*inputs, out=py_tif, **options)
    assert py_tif.read_bytes() == cli_tif.read_bytes()
    figures = {k: v for k, v in surface.summary.items() if k not in RUN_ONLY | {"top_left"}}
    assert figures == {k: v for k, v in cli.items() if k not in RUN_ONLY}
    assert surface.summary["out"] == str(py_tif)
    return surface


def test_the_demo_log_grids_as_the_cli_grids_it(tmp_path, processed):
    s = assert_same_surface(tmp_path, [processed, "--cell", "0.5"], processed, cell=0.5)
    assert s.summary["cells"] > 1000 and s.summary["notes"] == []
    bands = s.bands
    assert set(bands) == {"elevation", "uncertainty", "soundings", "tvu", "order"}
    shape = (s.summary["rows"], s.summary["columns"])
    assert all(b.shape == shape and b.dtype == np.float32 for b in bands.values())
    filled = ~np.isnan(bands["elevation"])
    assert filled.sum() == s.summary["cells"]
    assert all((~np.isnan(b) == filled).all() for b in bands.values())
    # A cell's count is its winning hypothesis' (node.rs), so at most all.
    assert 0 < bands["soundings"][filled].sum() <= s.summary["soundings"]
    # Meeting an order means meeting every looser one: the order band's
    # codes (1 strictest .. 4 loosest) give each order's count.
    codes = {"Exclusive": 1, "Special": 2, "1a": 3, "1b": 3, "2": 4}
    order = bands["order"][filled]
    for o in s.s44:
        code = codes[o["order"]]
        assert o["cells_meeting"] == int(((order >= 1) & (order <= code)).sum()), o


def test_raw_soundings_grid_as_the_cli_grids_them(tmp_path, processed):
    s = assert_same_surface(tmp_path, [processed, "--soundings", "raw"], [processed], soundings="raw")
    assert s.summary["cell_m"] == 0.25


def test_processed_columns_grid_as_their_sounding_file(tmp_path, dive):
    ply = tmp_path / "soundings.ply"
    run = seafuse_cli("process", "--sonar", str(dive / "sonar.s7k"), "--out", str(ply), "--json")
    assert run.returncode == 0, run.stderr
    processed = seafuse.process(dive / "sonar.s7k")
    zone = processed.summary["utm_zone"]
    # WGS 84 / UTM: 326zz north, 327zz south (a southern zone is negative).
    epsg = 32600 + zone if zone > 0 else 32700 - zone
    from_file = assert_same_surface(tmp_path, [ply, "--epsg", epsg], ply, epsg=epsg)
    from_columns = seafuse.grid(processed, epsg=epsg)
    assert from_columns.summary["cells"] == from_file.summary["cells"]
    for name, band in from_file.bands.items():
        np.testing.assert_array_equal(from_columns.bands[name], band, err_msg=name)


def test_an_array_of_rows_is_gridded_without_a_file(tmp_path):
    rows = np.array([[0.1, 0.1, -10.0, 0.1], [0.2, 0.2, -10.2, 0.1], [5.0, 5.0, -11.0, 0.2]])
    s = seafuse.grid(rows, cell=1.0, epsg=32633)
    assert (s.summary["cells"], s.summary["soundings"]) == (2, 3)
    assert s.summary["top_left"] == [0.0, 6.0]
    # North row first: the pair is in the southern row, west column.
    assert s.bands["elevation"][-1, 0] == pytest.approx(-10.1)
    assert s.bands["soundings"][-1, 0] == 2
    assert s.bands["elevation"][0, -1] == pytest.approx(-11.0)
    assert np.isnan(s.bands["elevation"][0, 0])


def test_a_missing_file_is_an_input_error_naming_it(tmp_path):
    missing = tmp_path / "gone.las"
    with pytest.raises(seafuse.InputError) as e:
        seafuse.grid(missing, epsg=32633)
    assert e.value.path == str(missing)


def test_a_damaged_log_is_an_input_error_naming_it(tmp_path, processed):
    cut = tmp_path / "cut.mcap"
    data = processed.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(seafuse.InputError) as e:
        seafuse.grid(cut)
    assert "cut.mcap" in str(e.value) and e.value.path == str(cut)


def test_a_file_without_uncertainty_is_an_input_error(dive_soundings):
    with pytest.raises(seafuse.InputError, match="uncertainty") as e:
        seafuse.grid(dive_soundings, epsg=32633)
    assert e.value.path == str(dive_soundings)


@pytest.mark.parametrize(
    "inputs, options",
    [
        (np.zeros((3, 4)), {"cell": 0.0, "epsg": 32633}),
        (np.zeros((3, 4)), {}),
        (np.zeros((3, 3)), {"epsg": 32633}),
        (np.zeros((3, 4)), {"epsg": 32633, "soundings": "smoothed"}),
        (np.zeros((3, 4)), {"epsg": -1}),
        ({"easting": np.zeros(3)}, {"epsg": 32633}),
    ],
)
def test_bad_settings_are_settings_errors(inputs, options):
    with pytest.raises(seafuse.SettingsError):
        seafuse.grid(inputs, **options)


def test_an_epsg_other_than_the_logs_zone_is_refused(processed):
    with pytest.raises(seafuse.SettingsError, match="EPSG"):
        seafuse.grid(processed, epsg=32601)


def test_only_flagged_soundings_is_no_result():
    rows = np.array([[0.1, 0.1, -10.0, 0.1, 4.0]])
    with pytest.raises(seafuse.NoResultError):
        seafuse.grid(rows, epsg=32633)


def test_a_model_adds_the_difference_band_as_the_cli_does(tmp_path, processed):
    demo_dir = processed.parents[1]
    model, placement = demo_dir / "photogrammetry.ply", demo_dir / "model_to_utm.txt"
    cli_args = [processed, "--cell", "0.5", "--model", model, "--model-to-utm", placement]
    s = assert_same_surface(
        tmp_path, cli_args, processed, cell=0.5, model=model, model_to_utm=placement
    )
    assert s.summary["model_difference"] is True
    assert any(str(model) in n for n in s.summary["notes"]), s.summary["notes"]
    diff = s.bands["difference"]
    assert diff.shape == s.bands["elevation"].shape
    over = ~np.isnan(diff)
    # The model covers the wreck, a part of the survey; every cell with a
    # difference has soundings.
    assert 0 < over.sum() < s.summary["cells"]
    assert not np.isnan(s.bands["elevation"][over]).any()
    # The demo's soundings and its model agree to centimetres where both are.
    assert abs(float(np.median(diff[over]))) < 0.1
    with pytest.raises(seafuse.InputError):
        seafuse.grid(processed, model=tmp_path / "missing.ply", model_to_utm=placement)
