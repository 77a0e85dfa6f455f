//! `seafuse grid` on a synthetic survey of a known seabed, read back by
//! GDAL (`gdalinfo -json`, `gdal_translate -of XYZ`, from Debian's
//! `gdal-bin`): the CRS, the bands, nodata, and each cell's depth and
//! uncertainty against the surface the soundings were drawn from, with
//! spikes the filters "missed", flagged soundings and photogrammetry
//! points that must not count.

use seafuse_core::cloud::{PointCloud, ScalarKind, write_cloud};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

const E0: f64 = 456_000.0;
const N0: f64 = 3_987_000.0;

/// The seabed: 50 m deep, a slope and a long swell of sand waves.
fn seabed(e: f64, n: f64) -> f64 {
    -50.0 + 0.05 * (e - E0) - 0.02 * (n - N0) + 0.3 * ((e - E0) / 6.0).sin()
}

/// A small deterministic generator (xorshift) and normal deviates, so the
/// test needs no random crate and is the same on every run.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Soundings over a 20 m × 12 m patch: TPU 3–8 cm, 1 % spikes 1.5 m up
/// that no filter flagged, 2 % flagged soundings 5 m off, and a few
/// photogrammetry points 3 m up (source 2).
fn soundings() -> PointCloud {
    let mut rng = Rng(0x5eaf_05e0);
    let (mut pos, mut sigma, mut flags, mut source) = (vec![], vec![], vec![], vec![]);
    for _ in 0..60_000 {
        // Clear of the patch edges by more than the LAS millimetre rounding.
        let e = E0 + 0.01 + 19.98 * rng.uniform();
        let n = N0 + 0.01 + 11.98 * rng.uniform();
        let s = 0.03 + 0.05 * rng.uniform();
        let mut z = seabed(e, n) + s * rng.normal();
        let r = rng.uniform();
        let (mut f, mut src) = (0.0, 1.0);
        if r < 0.01 {
            z += 1.5;
        } else if r < 0.03 {
            z -= 5.0;
            f = 4.0;
        } else if r < 0.035 {
            z += 3.0;
            src = 2.0;
        }
        pos.push([e, n, z]);
        sigma.push(s);
        flags.push(f);
        source.push(src);
    }
    let mut c = PointCloud::from_positions(pos);
    c.set_attribute("uncertainty", ScalarKind::F32, sigma).unwrap();
    c.set_attribute("flags", ScalarKind::U16, flags).unwrap();
    c.set_attribute("source", ScalarKind::U8, source).unwrap();
    c
}

/// Whether GDAL's tools are here; in CI (SEAFUSE_REQUIRE_PYTHON_MCAP set,
/// the flag the independent-reader checks share) their absence fails.
fn have_gdal() -> bool {
    let ok = Command::new("gdalinfo").arg("--version").output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("SEAFUSE_REQUIRE_PYTHON_MCAP").is_none(),
            "CI needs gdalinfo (Debian gdal-bin, installed by .ci/run)"
        );
        eprintln!("SKIPPING the GDAL read-back: no gdalinfo (apt-get install gdal-bin)");
    }
    ok
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One band as GDAL reads it: (easting, northing of the cell centre, value).
fn band(tif: &Path, b: u32, dir: &Path) -> Vec<[f64; 3]> {
    let xyz = dir.join(format!("band{b}.xyz"));
    let out = Command::new("gdal_translate")
        .args(["-q", "-of", "XYZ", "-b", &b.to_string(), s(tif), s(&xyz)])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::read_to_string(&xyz)
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|w| w.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

#[test]
fn grid_of_a_known_seabed_reads_back_in_gdal() {
    let dir = tempfile::tempdir().unwrap();
    let las = dir.path().join("soundings.las");
    write_cloud(&las, &soundings(), Some(32633)).unwrap();
    let tif = dir.path().join("surface.tif");
    let out = Command::new(env!("CARGO_BIN_EXE_seafuse"))
        .args(["grid", s(&las), "--out", s(&tif), "--cell", "0.5", "--epsg", "32633", "--json"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(summary["ok"], true);
    assert_eq!(summary["epsg"], 32633);
    assert_eq!((summary["columns"].as_u64(), summary["rows"].as_u64()), (Some(40), Some(24)));
    // 60 000 draws less the 2.5 % flagged or photogrammetry.
    let gridded = summary["soundings"].as_u64().unwrap();
    assert!((58_000..59_000).contains(&gridded), "{summary}");
    let orders = summary["s44"].as_array().unwrap();
    assert_eq!(orders.len(), 5);
    assert_eq!(orders[0]["order"], "Exclusive");
    // TPU of 3–8 cm at 50 m: every cell meets Exclusive (0.41 m at 95 %).
    assert_eq!(orders[0]["fraction"], 1.0, "{summary}");
    if !have_gdal() {
        return;
    }
    let info = Command::new("gdalinfo").args(["-json", s(&tif)]).output().unwrap();
    assert!(info.status.success(), "{}", String::from_utf8_lossy(&info.stderr));
    let info: Value = serde_json::from_slice(&info.stdout).unwrap();
    let wkt = info["coordinateSystem"]["wkt"].as_str().unwrap();
    assert!(wkt.contains("UTM zone 33N") && wkt.contains(r#"ID["EPSG",32633]"#), "{wkt}");
    assert_eq!(info["size"], serde_json::json!([40, 24]));
    let gt: Vec<f64> =
        info["geoTransform"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(gt, vec![E0, 0.5, 0.0, N0 + 12.0, 0.0, -0.5]);
    let bands = info["bands"].as_array().unwrap();
    assert_eq!(bands.len(), 5, "no model: no difference band");
    for (b, name) in
        bands.iter().zip(["elevation", "uncertainty", "soundings", "S-44 TVU", "S-44 order"])
    {
        assert_eq!(b["type"], "Float32");
        assert_eq!(b["noDataValue"], 1_000_000.0);
        assert_eq!(b["block"], serde_json::json!([256, 256]), "tiled");
        assert!(b["description"].as_str().unwrap().starts_with(name), "{b}");
    }
    assert_eq!(info["metadata"]["IMAGE_STRUCTURE"]["COMPRESSION"], "DEFLATE");

    let depth = band(&tif, 1, dir.path());
    let sigma = band(&tif, 2, dir.path());
    let count = band(&tif, 3, dir.path());
    let (mut sq, mut worst, mut covered, mut cells, mut total) = (0.0, 0.0f64, 0, 0, 0.0);
    for ((d, u), c) in depth.iter().zip(&sigma).zip(&count) {
        assert_eq!((d[0], d[1]), (u[0], u[1]));
        if d[2] == 1_000_000.0 {
            continue;
        }
        let err = d[2] - seabed(d[0], d[1]);
        sq += err * err;
        worst = worst.max(err.abs());
        covered += usize::from(err.abs() <= 1.96 * u[2]);
        cells += 1;
        total += c[2];
    }
    let rms = (sq / cells as f64).sqrt();
    eprintln!(
        "grid vs seabed: {cells} cells, depth error RMS {rms:.4} m, worst {worst:.3} m, {:.1} % within 1.96 sigma",
        100.0 * covered as f64 / cells as f64
    );
    assert_eq!(cells, 960, "every cell has soundings");
    // ~60 soundings a cell of 3–8 cm: the mean is good to a centimetre,
    // and no spike (1.5 m up, 1 % of soundings) pulls a cell.
    assert!(rms < 0.015, "RMS {rms}");
    assert!(worst < 0.06, "worst {worst}");
    assert!(covered as f64 >= 0.95 * cells as f64, "{covered} of {cells} within 1.96 sigma");
    // The winners hold all but the spikes.
    assert!(total > 0.985 * gridded as f64 && total < gridded as f64, "{total} of {gridded}");
}

#[test]
fn grid_refuses_what_it_cannot_grid() {
    let dir = tempfile::tempdir().unwrap();
    let bare = dir.path().join("bare.xyz");
    std::fs::write(&bare, "456000 3987000 -50\n").unwrap();
    let tif = dir.path().join("x.tif");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_seafuse")).args(args).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stdout).to_string())
    };
    let (code, stdout) = run(&["grid", s(&bare), "--out", s(&tif), "--epsg", "32633", "--json"]);
    assert_eq!(code, Some(3), "{stdout}");
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(v["error"].as_str().unwrap().contains("uncertainty"), "{v}");
    let (code, stdout) = run(&["grid", s(&bare), "--out", s(&tif), "--cell", "0", "--json"]);
    assert_eq!(code, Some(2), "{stdout}");
    assert!(!tif.exists());
}
