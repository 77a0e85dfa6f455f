"""A season's dives re-processed and registered in parallel with Dask.

Each dive is a directory as the vehicle's files come ashore: ``sonar.s7k``
and the divers' ``photogrammetry.ply``, and any navigation files
(``--nav ins.nmea`` names them; without, the navigation records inside the
7k stream are used, which share the sonar's clock). One Dask task per
dive runs :func:`seafuse.process` then :func:`seafuse.register` and gives
one row; the rows come back as one table, in the order the dives were
given. seafuse releases the GIL and gives the same answer for the same
input on any machine, so the table does not depend on how many workers
ran it or where.

On this machine (a local cluster of 2 worker processes)::

    python season_dask.py dives/*/ --workers 2

Against a scheduler of many machines (``dask scheduler`` and ``dask
worker`` on each, the dives on a shared file system)::

    python season_dask.py /survey/2024/*/ --scheduler tcp://head:8786
"""

import argparse
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

import seafuse

#: The table's columns, in order.
COLUMNS = (
    "dive",
    "pings",
    "soundings",
    "accepted",
    "fitness",
    "inlier_rmse",
    "rmse",
    "correspondences",
    "converged",
    "degenerate",
    "transform",
)


def dive_row(
    dive: str, nav: Sequence[str] = (), config: Optional[str] = None, **options: Any
) -> Dict[str, Any]:
    """One dive: its recorded files through the processing chain, its
    accepted soundings registered against its model. ``nav`` names the
    dive's navigation files; ``config`` is the season's new seafused TOML
    (filters, mounting, registration); ``options`` go to
    :func:`seafuse.register`. Runs on a worker; the row is plain values."""
    d = Path(dive)
    run = seafuse.process(d / "sonar.s7k", nav=[d / n for n in nav], config=config)
    c = run.columns
    keep = c["flags"] == 0
    # The .xyz convention the registration takes: z up, so depth negated.
    soundings = np.column_stack([c["easting"][keep], c["northing"][keep], -c["depth"][keep]])
    reg = seafuse.register(d / "photogrammetry.ply", soundings, config=config, **options)
    return {
        "dive": d.name,
        "pings": run.summary["pings"],
        "soundings": len(keep),
        "accepted": len(soundings),
        "fitness": reg.fitness,
        "inlier_rmse": reg.inlier_rmse,
        "rmse": reg.rmse,
        "correspondences": reg.correspondences,
        "converged": reg.converged,
        "degenerate": ",".join(reg.degenerate),
        "transform": tuple(float(x) for x in reg.transform.ravel()),
    }


def season(
    client: Any,
    dives: Sequence[str],
    nav: Sequence[str] = (),
    config: Optional[str] = None,
    **options: Any,
) -> List[Dict[str, Any]]:
    """Every dive as one task on ``client``'s cluster (arguments as
    :func:`dive_row`'s); the rows gathered in the dives' order. A dive that
    fails raises its seafuse error here."""
    futures = [
        client.submit(
            dive_row, os.fspath(d), tuple(nav), config, key=f"dive-{i}-{Path(d).name}", **options
        )
        for i, d in enumerate(dives)
    ]
    return client.gather(futures)


def one_by_one(
    dives: Sequence[str], nav: Sequence[str] = (), config: Optional[str] = None, **options: Any
) -> List[Dict[str, Any]]:
    """The same table without Dask, one dive after the other."""
    return [dive_row(os.fspath(d), tuple(nav), config, **options) for d in dives]


def print_table(rows: List[Dict[str, Any]]) -> None:
    print(f"{'dive':<16} {'pings':>6} {'soundings':>10} {'fitness':>8} {'inl.rmse':>9} {'corr':>8}  conv")
    for r in rows:
        print(
            f"{r['dive']:<16} {r['pings']:>6} {r['soundings']:>10} {r['fitness']:>8.4f}"
            f" {r['inlier_rmse']:>9.4f} {r['correspondences']:>8}  {r['converged']}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dives", nargs="+", help="dive directories")
    ap.add_argument("--nav", nargs="*", default=[], help="navigation file names in each dive")
    ap.add_argument("--config", help="seafused TOML for processing and registration")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--workers", type=int, default=2, help="local cluster size (without --scheduler)")
    args = ap.parse_args()

    from dask.distributed import Client, LocalCluster

    if args.scheduler:
        client = Client(args.scheduler)
    else:
        # One thread per worker: each seafuse call already uses the cores.
        client = Client(LocalCluster(n_workers=args.workers, threads_per_worker=1))
    with client:
        print_table(season(client, args.dives, args.nav, args.config))


if __name__ == "__main__":
    main()
