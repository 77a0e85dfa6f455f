"""`seafuse.register` against `seafuse register --json` on the same files."""

import json

import numpy as np
import pytest

import seafuse
from conftest import seafuse_cli


def cli_register(model, soundings, *more):
    run = seafuse_cli("register", "--model", str(model), "--soundings", str(soundings), "--json", *more)
    assert run.returncode == 0, run.stdout + run.stderr
    v = json.loads(run.stdout)
    assert v.pop("ok") is True
    return v


def without_times(v):
    # Host timings are the one part of the answer that differs run to run.
    v = dict(v)
    v.pop("seconds")
    return v


@pytest.fixture(scope="module")
def cli(dive, dive_soundings):
    return cli_register(dive / "photogrammetry.ply", dive_soundings)


def test_files_match_the_cli_bit_for_bit(dive, dive_soundings, cli):
    r = seafuse.register(dive / "photogrammetry.ply", dive_soundings)
    got = json.loads(r.to_json())
    assert without_times(got) == without_times(cli)
    # The attributes are the same numbers, not re-rounded copies.
    assert r.fitness == cli["fitness"]
    assert r.inlier_rmse == cli["inlier_rmse"]
    assert r.rmse == cli["rmse"]
    assert r.mean_distance == cli["mean_distance"]
    assert r.std_distance == cli["std_distance"]
    assert r.correspondences == cli["correspondences"]
    assert r.converged == cli["converged"]
    assert r.degenerate == cli["degenerate"]
    assert r.transform.shape == (4, 4) and r.transform.dtype == np.float64
    assert np.array_equal(r.transform, np.array(cli["transform"]))


def test_arrays_match_the_files(dive, dive_soundings, cli):
    soundings = np.loadtxt(dive_soundings, comments="#")[:, :3]
    import plyfile

    ply = plyfile.PlyData.read(str(dive / "photogrammetry.ply"))["vertex"]
    model = np.column_stack([ply["x"], ply["y"], ply["z"]]).astype(np.float64)
    r = seafuse.register(model, soundings)
    got = json.loads(r.to_json())
    # The model's normals come with the file and not with bare points, so
    # compare with the CLI on the same bare points.
    assert r.correspondences > 0
    bare = dive_soundings.parent / "bare_model.xyz"
    np.savetxt(bare, model, fmt="%.17g")
    assert without_times(got) == without_times(cli_register(bare, dive_soundings))


def test_options_reach_the_registration(dive, dive_soundings):
    cli = cli_register(dive / "photogrammetry.ply", dive_soundings, "--coarse", "gravity", "--voxel", "0.08")
    r = seafuse.register(dive / "photogrammetry.ply", dive_soundings, coarse="gravity", voxel=0.08)
    assert without_times(json.loads(r.to_json())) == without_times(cli)
    assert r.voxel == cli["voxel"]


def test_the_same_input_gives_the_same_answer(dive, dive_soundings):
    a = seafuse.register(dive / "photogrammetry.ply", dive_soundings)
    b = seafuse.register(dive / "photogrammetry.ply", dive_soundings)
    assert without_times(json.loads(a.to_json())) == without_times(json.loads(b.to_json()))
