"""`seafuse.export` against `seafuse export` on the demo log: the same
files byte for byte (LAS, LAZ, PLY, XYZ; with the model and without), the
same figures, and the documented exception for each kind of bad input."""

import json
from pathlib import Path

import pytest

import seafuse
from conftest import seafuse_cli

FORMATS = ("las", "laz", "ply", "xyz")
# Figures that depend on the run, not on the files.
RUN_ONLY = {"out", "write_seconds", "prepare_seconds"}


@pytest.fixture(scope="module")
def processed(demo) -> Path:
    return Path(demo["processed_log"])


@pytest.fixture(scope="module")
def model(processed) -> dict:
    """The demo's model and its placement, as the CLI's products test uses them."""
    out = processed.parent.parent
    return {"model": out / "photogrammetry.ply", "model_to_utm": out / "model_to_utm.txt"}


def assert_same_export(tmp_path, processed, cli_flags, **options):
    cli_outs = [tmp_path / f"cli.{f}" for f in FORMATS]
    py_outs = [tmp_path / f"py.{f}" for f in FORMATS]
    outs = [a for o in cli_outs for a in ("--out", str(o))]
    run = seafuse_cli("export", str(processed), *outs, *map(str, cli_flags), "--json")
    assert run.returncode == 0, run.stdout + run.stderr
    cli = json.loads(run.stdout)
    summary = seafuse.export(processed, out=py_outs, **options)
    for c, p in zip(cli_outs, py_outs):
        assert p.read_bytes() == c.read_bytes(), p.name
    assert {k: v for k, v in summary.items() if k not in RUN_ONLY} == {
        k: v for k, v in cli.items() if k not in RUN_ONLY
    }
    assert summary["out"] == [str(p) for p in py_outs]
    return summary


def test_soundings_and_model_export_as_the_cli_exports_them(tmp_path, processed, model):
    flags = ["--model", model["model"], "--model-to-utm", model["model_to_utm"]]
    s = assert_same_export(tmp_path, processed, flags, **model)
    assert s["multibeam"] > 100_000 and s["photogrammetry"] > 100_000 and s["matched"] > 0


def test_raw_accepted_multibeam_exports_as_the_cli_exports_it(tmp_path, processed):
    flags = ["--source", "multibeam", "--soundings", "raw", "--accepted-only"]
    s = assert_same_export(
        tmp_path, processed, flags, source="multibeam", soundings="raw", accepted_only=True
    )
    assert s["photogrammetry"] == 0 and s["corrected"] == 0


def test_a_missing_log_is_an_input_error(tmp_path):
    with pytest.raises(seafuse.InputError, match="gone.mcap"):
        seafuse.export(tmp_path / "gone.mcap", out=tmp_path / "x.las", source="multibeam")


def test_an_unknown_output_format_is_an_input_error_naming_it(tmp_path, processed):
    with pytest.raises(seafuse.InputError) as e:
        seafuse.export(processed, out=tmp_path / "x.obj", source="multibeam")
    assert e.value.path == str(tmp_path / "x.obj")


@pytest.mark.parametrize(
    "options",
    [
        {"soundings": "smoothed", "source": "multibeam"},
        {"source": "sidescan"},
        # No model anywhere (the default config does not exist here) and
        # points of the model asked for.
        {"config": "/nonexistent/seafused.toml", "source": "all"},
    ],
)
def test_bad_settings_are_settings_errors(tmp_path, processed, options):
    with pytest.raises(seafuse.SettingsError):
        seafuse.export(processed, out=tmp_path / "x.ply", **options)
