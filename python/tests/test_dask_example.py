"""The README's season example: dives on a local Dask cluster of two
workers give the table running them one by one gives."""

import sys

import pytest

from conftest import REPO, simulate_dive

distributed = pytest.importorskip("dask.distributed")
sys.path.insert(0, str(REPO / "python/examples"))
import season_dask  # noqa: E402

DIVES = 4


@pytest.fixture(scope="module")
def dives(tmp_path_factory):
    # The two-line survey, each dive with its own seed (noise, outliers, drift).
    root = tmp_path_factory.mktemp("season")
    return [str(simulate_dive(root / f"dive{i}", seed=100 + i)) for i in range(DIVES)]


def test_the_cluster_gives_the_table_of_one_by_one(dives, monkeypatch):
    # The workers are new processes: they import the example as the test did.
    monkeypatch.setenv("PYTHONPATH", str(REPO / "python/examples"))
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    with cluster, distributed.Client(cluster) as client:
        with distributed.get_task_stream(client) as stream:
            table = season_dask.season(client, dives)
    # One task per dive, and the two workers shared them.
    tasks = [t for t in stream.data if str(t["key"]).startswith("dive-")]
    assert len(tasks) == DIVES
    assert len({t["worker"] for t in tasks}) == 2
    assert [r["dive"] for r in table] == [f"dive{i}" for i in range(DIVES)]
    assert all(tuple(r) == season_dask.COLUMNS for r in table)
    # Fitness counts every sounding, most of them off the model: judge the fit.
    assert all(r["converged"] and r["inlier_rmse"] < 0.05 for r in table), table
    assert table == season_dask.one_by_one(dives)
