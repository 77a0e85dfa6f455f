"""Shared fixtures: the workspace's own binaries (built by the Rust tests in
the `checked` profile) make the data these tests compare against."""

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def binary(name: str) -> Path:
    """A workspace binary: `SEAFUSE_BIN_DIR`, else the `checked` profile of
    `CARGO_TARGET_DIR` (or `target/`). A missing one fails: a test that ran
    an older or no binary would prove nothing."""
    bin_dir = os.environ.get("SEAFUSE_BIN_DIR")
    if bin_dir is None:
        target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
        bin_dir = target / "checked"
    path = Path(bin_dir) / name
    if not path.is_file():
        pytest.fail(f"{path} not built: run `cargo build --profile checked --bins` first")
    return path


def seafuse_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary("seafuse")), *args], capture_output=True, text=True)


def scenario(out: Path, seed: int, duration_s: float) -> Path:
    """The bundled two-line survey cut to `duration_s`, with its own seed."""
    text = (REPO / "sim/scenarios/onboard_short.toml").read_text()
    text = text.replace("seed = 88", f"seed = {seed}", 1)
    text = text.replace("max_duration_s = 40.0", f"max_duration_s = {duration_s}", 1)
    assert f"seed = {seed}" in text and f"max_duration_s = {duration_s}" in text
    path = out / "scenario.toml"
    path.write_text(text)
    return path


def simulate_dive(out: Path, seed: int, duration_s: float = 40.0) -> Path:
    """A dive as a surveyor brings it ashore: `sonar.s7k`, `ins.nmea` and
    the divers' `photogrammetry.ply`."""
    out.mkdir(parents=True, exist_ok=True)
    run = subprocess.run(
        [str(binary("seafuse-sim")), str(scenario(out, seed, duration_s)), "--out", str(out), "--files"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    return out


@pytest.fixture(scope="session")
def dive(tmp_path_factory) -> Path:
    return simulate_dive(tmp_path_factory.mktemp("dive"), seed=88)


@pytest.fixture(scope="session")
def dive_soundings(dive) -> Path:
    """The dive's soundings as `seafuse process` writes them (.xyz)."""
    out = dive / "soundings.xyz"
    run = seafuse_cli("process", "--sonar", str(dive / "sonar.s7k"), "--out", str(out), "--json")
    assert run.returncode == 0, run.stderr
    json.loads(run.stdout)
    return out


@pytest.fixture(scope="session")
def demo(tmp_path_factory) -> dict:
    """`seafuse demo` on the two-line survey: its answer, with the paths of
    the raw and processed logs it wrote."""
    out = tmp_path_factory.mktemp("demo")
    scenario_path = REPO / "sim/scenarios/onboard_short.toml"
    run = seafuse_cli("demo", "--json", "--scenario", str(scenario_path), "--out", str(out))
    # Exit 1 is a result out of the nominal survey's bounds (this short one
    # has too few pings on PPS time); the logs are whole all the same.
    assert run.returncode in (0, 1), run.stdout + run.stderr
    answer = json.loads(run.stdout)
    assert Path(answer["processed_log"]).is_file(), answer
    return answer
