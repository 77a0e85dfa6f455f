"""`seafuse.read_log` on the demo's logs, against the `mcap` package's own
reader and `seafuse export` of the same log."""

from collections import Counter
from pathlib import Path

import numpy as np
import plyfile
import pytest
from mcap.reader import make_reader

import seafuse
from conftest import seafuse_cli


@pytest.fixture(scope="module")
def processed(demo) -> Path:
    return Path(demo["processed_log"])


@pytest.fixture(scope="module")
def topic_counts(processed) -> Counter:
    with open(processed, "rb") as f:
        return Counter(channel.topic for _, channel, _ in make_reader(f).iter_messages())


def test_every_message_of_each_topic_is_read(processed, topic_counts):
    log = seafuse.read_log(processed)
    walks = {
        ("/mbes/swath",): log.swaths,
        ("/nav/pose",): log.poses,
        ("/registration/correction",): log.corrections,
        ("/health", "/health/modem"): log.health,
    }
    for topics, walk in walks.items():
        expected = sum(topic_counts[t] for t in topics)
        assert expected > 0, topics
        assert sum(1 for _ in walk()) == expected, topics


def test_swaths_are_the_soundings_export_writes(tmp_path, processed):
    out = tmp_path / "raw.ply"
    run = seafuse_cli(
        "export", str(processed), "--soundings", "raw", "--source", "multibeam", "--out", str(out)
    )
    assert run.returncode == 0, run.stdout + run.stderr
    ply = plyfile.PlyData.read(str(out))["vertex"]
    swaths = list(seafuse.read_log(processed).swaths())
    cols = {k: np.concatenate([s["soundings"][k] for s in swaths]) for k in swaths[0]["soundings"]}
    assert len(cols["ping"]) == len(ply["x"]) > 0
    assert np.array_equal(cols["ping"], ply["ping"])
    assert np.array_equal(cols["beam"], ply["beam"])
    assert np.array_equal(cols["flags"], ply["flags"])
    assert np.allclose(cols["easting"], ply["x"], rtol=0, atol=1e-6)
    assert np.allclose(cols["northing"], ply["y"], rtol=0, atol=1e-6)
    assert np.allclose(-cols["depth"], ply["z"], rtol=0, atol=1e-6)
    first = swaths[0]
    assert first["utm_zone"] == 33 and len(first["pose"]) == 6
    assert all((s["soundings"]["ping"] == s["ping"]).all() for s in swaths)
    assert all((s["soundings"]["time_utc_ns"] == s["time_utc_ns"]).all() for s in swaths)


def test_poses_corrections_and_health_decode(processed, demo):
    log = seafuse.read_log(processed)
    poses = list(log.poses())
    assert all(np.isfinite([p["easting"], p["northing"], p["depth"], p["heading"]]).all() for p in poses)
    times = [p["time_utc_ns"] for p in poses]
    assert times == sorted(times)
    corrections = list(log.corrections())
    accepted = [c for c in corrections if c["accepted"]]
    assert len(accepted) == demo["onboard"]["accepted"] > 0
    for c in accepted:
        assert c["transform"].shape == (4, 4) and c["reason"] is None
        assert c["state"] in ("searching", "tracking", "lost") and c["fitness"] > 0
    # A replay logs no host-time snapshots, only the modem's summary.
    (modem,) = list(log.health())
    assert modem["topic"] == "/health/modem" and modem["snapshot"]["size"] == 48
    assert modem["snapshot"]["status"]["pings"] > 0


def test_a_damaged_log_is_an_input_error_naming_it(tmp_path, processed):
    cut = tmp_path / "cut.mcap"
    data = processed.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(seafuse.InputError) as e:
        for _ in seafuse.read_log(cut).swaths():
            pass
    assert e.value.path == str(cut)
    assert "cut.mcap" in str(e.value)


def test_a_missing_log_or_unknown_topic_is_refused(tmp_path, processed):
    with pytest.raises(seafuse.InputError, match="nothing.mcap"):
        seafuse.read_log(tmp_path / "nothing.mcap")
    with pytest.raises(seafuse.SettingsError, match="topic"):
        seafuse.Messages(str(processed), "sonar")
