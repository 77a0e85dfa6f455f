"""Each way a call can fail raises its documented exception, naming the
file or option."""

import numpy as np
import pytest

import seafuse
from seafuse import errors


def test_the_hierarchy_is_as_documented():
    for cls in (seafuse.InputError, seafuse.SettingsError, seafuse.NoResultError):
        assert issubclass(cls, seafuse.Error)
    assert issubclass(seafuse.SettingsError, ValueError)
    assert seafuse.Error is errors.Error


def test_a_missing_file_is_an_input_error_naming_it(tmp_path, dive):
    missing = tmp_path / "no_such_model.ply"
    with pytest.raises(seafuse.InputError) as e:
        seafuse.register(missing, dive / "photogrammetry.ply")
    assert e.value.path == str(missing)
    assert "no_such_model.ply" in str(e.value)


def test_a_malformed_file_is_an_input_error_naming_it(tmp_path, dive):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nend_header\n\x00\x01")
    with pytest.raises(seafuse.InputError) as e:
        seafuse.register(bad, dive / "photogrammetry.ply")
    assert e.value.path == str(bad)
    assert "broken.ply" in str(e.value)


def test_an_unknown_format_is_an_input_error(tmp_path, dive):
    odd = tmp_path / "cloud.obj"
    odd.write_text("v 0 0 0\n")
    with pytest.raises(seafuse.InputError, match="cloud.obj"):
        seafuse.register(odd, dive / "photogrammetry.ply")


def test_bad_options_are_settings_errors_naming_them(dive):
    model = dive / "photogrammetry.ply"
    with pytest.raises(seafuse.SettingsError, match="coarse"):
        seafuse.register(model, model, coarse="sideways")
    with pytest.raises(seafuse.SettingsError, match="min_fitness"):
        seafuse.register(model, model, min_fitness=3.0)
    with pytest.raises(seafuse.SettingsError, match="no_such_option"):
        seafuse.register(model, model, no_such_option=1)
    with pytest.raises(seafuse.SettingsError, match=r"\(N, 3\)"):
        seafuse.register(np.zeros((5, 2)), model)


def test_soundings_that_fit_no_surface_give_no_result(dive):
    model = dive / "photogrammetry.ply"
    with pytest.raises(seafuse.NoResultError, match="too few soundings"):
        seafuse.register(model, np.zeros((5, 3)))
    # A cloud of points scattered through a box is no seabed: nothing fits.
    rng = np.random.default_rng(1)
    scattered = rng.uniform([-15.0, -15.0, -60.0], [15.0, 15.0, -45.0], size=(20000, 3))
    with pytest.raises(seafuse.NoResultError, match="no transform"):
        seafuse.register(model, scattered)
