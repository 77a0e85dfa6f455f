#!/usr/bin/env bash
# Installs what seafuse's tests and demo need beyond the Rust toolchain and
# Python 3: the Python readers used to cross-check MCAP/LAS/PLY output
# (pyproj reads the LAS CRS; jsonschema and protobuf decode the log by its
# schemas; rosbags reads the ROS 2 conversion back), and what the Python
# package needs to be built and tested (maturin, pytest, dask.distributed:
# .ci/python-tests).
# Idempotent; safe to re-run.
set -euo pipefail
py_pkgs=(mcap laspy lazrs plyfile numpy pyproj jsonschema protobuf rosbags maturin pytest "dask[distributed]")
if ! python3 -c "import mcap, laspy, lazrs, plyfile, numpy, pyproj, jsonschema, google.protobuf, rosbags, maturin, pytest, dask.distributed" 2>/dev/null; then
  python3 -m pip install --quiet --disable-pip-version-check "${py_pkgs[@]}"
fi
