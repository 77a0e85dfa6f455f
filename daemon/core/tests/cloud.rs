//! Point-cloud files: round trips through every writer, the PLY variants a
//! photogrammetry package writes, XYZ dialects, and bad files whose errors
//! name the file and the line or byte offset.

use seafuse_core::cloud::{self, CloudError, Location, PointCloud, ScalarKind};
use std::path::Path;

fn sample() -> PointCloud {
    let positions: Vec<[f64; 3]> = (0..50)
        .map(|i| {
            [
                456_123.456 + i as f64 * 0.01,
                3_987_654.321 - i as f64 * 0.02,
                -57.25 + i as f64 * 0.001,
            ]
        })
        .collect();
    let mut c = PointCloud::from_positions(positions);
    c.colours = Some((0..50).map(|i| [i as u8, 200, 255 - i as u8]).collect());
    c.set_attribute("ping", ScalarKind::U32, (0..50).map(|i| 1000.0 + i as f64).collect()).unwrap();
    c.set_attribute("beam", ScalarKind::U16, (0..50).map(|i| (i % 512) as f64).collect()).unwrap();
    c.set_attribute("flags", ScalarKind::U16, (0..50).map(|i| (i % 3) as f64).collect()).unwrap();
    c.set_attribute("uncertainty", ScalarKind::F32, (0..50).map(|i| 0.01 * i as f64).collect())
        .unwrap();
    c
}

fn close(a: &[[f64; 3]], b: &[[f64; 3]], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(b) {
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() <= tol, "{p:?} vs {q:?}");
        }
    }
}

#[test]
fn ply_round_trip_keeps_utm_precision_colours_and_attributes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.ply");
    let c = sample();
    cloud::write_ply(&path, &c, Some(32633)).unwrap();
    let back = cloud::read_cloud(&path).unwrap();
    assert_eq!(back.positions, c.positions);
    assert_eq!(back.colours, c.colours);
    for name in ["ping", "beam", "flags"] {
        assert_eq!(back.attribute(name).unwrap().values, c.attribute(name).unwrap().values);
    }
    let u = back.attribute("uncertainty").unwrap();
    assert_eq!(u.kind, ScalarKind::F32);
    assert!((u.values[7] - 0.07).abs() < 1e-7);
}

#[test]
fn las_and_laz_round_trip_with_crs_and_extra_bytes() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["s.las", "s.laz"] {
        let path = dir.path().join(name);
        let c = sample();
        cloud::write_cloud(&path, &c, Some(32633)).unwrap();
        let back = cloud::read_cloud(&path).unwrap();
        close(&back.positions, &c.positions, 0.0006);
        assert_eq!(back.colours, c.colours);
        assert_eq!(back.attribute("ping").unwrap().values, c.attribute("ping").unwrap().values);
        let reader = las::Reader::from_path(&path).unwrap();
        let header = reader.header();
        assert_eq!((header.version().major, header.version().minor), (1, 4));
        assert_eq!(header.point_format().to_u8().unwrap(), 7);
        assert!(header.has_wkt_crs());
        assert!(header.gps_time_type().is_standard());
        let wkt = String::from_utf8_lossy(header.get_wkt_crs_bytes().expect("WKT VLR")).to_string();
        assert!(wkt.starts_with("COMPD_CS["), "{wkt}");
        assert!(wkt.contains(r#"AUTHORITY["EPSG","32633"]"#), "{wkt}");
        assert!(wkt.contains(r#"AUTHORITY["EPSG","5829"]"#), "{wkt}");
        let classes: Vec<u8> = las::Reader::from_path(&path)
            .unwrap()
            .points()
            .map(|p| u8::from(p.unwrap().classification))
            .collect();
        // flags = i % 3: accepted every third point, the rest flagged.
        let expected: Vec<u8> = (0..50).map(|i| if i % 3 == 0 { 40 } else { 7 }).collect();
        assert_eq!(classes, expected);
    }
}

#[test]
fn las_gps_time_is_adjusted_standard_and_photogrammetry_has_its_class() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.laz");
    let mut c = sample();
    c.colours = None;
    // 2024-03-01 00:00:00 UTC, GPS − UTC = 18 s.
    let t0 = 1_709_251_200.0;
    c.set_attribute("time", ScalarKind::F64, (0..50).map(|i| t0 + 0.05 * i as f64).collect())
        .unwrap();
    c.set_attribute(
        "source",
        ScalarKind::U8,
        (0..50).map(|i| 1.0 + (i >= 40) as u8 as f64).collect(),
    )
    .unwrap();
    cloud::write_cloud(&path, &c, Some(32633)).unwrap();
    let mut reader = las::Reader::from_path(&path).unwrap();
    assert_eq!(reader.header().point_format().to_u8().unwrap(), 6);
    for (i, p) in reader.points().enumerate() {
        let p = p.unwrap();
        let expected = t0 + 0.05 * i as f64 - 315_964_800.0 + 18.0 - 1e9;
        assert!((p.gps_time.unwrap() - expected).abs() < 1e-6, "{i}: {:?}", p.gps_time);
        let class = u8::from(p.classification);
        let want = if i >= 40 {
            64
        } else if i % 3 == 0 {
            40
        } else {
            7
        };
        assert_eq!(class, want, "point {i}");
        assert_eq!(p.point_source_id, if i >= 40 { 2 } else { 1 });
    }
}

#[test]
fn xyz_round_trip_and_dialects() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.xyz");
    let c = sample();
    cloud::write_xyz(&path, &c, None).unwrap();
    let back = cloud::read_cloud(&path).unwrap();
    close(&back.positions, &c.positions, 0.00006);
    assert_eq!(back.colours, c.colours);

    let text = "# SonarWiz export\nx,y,z\n\n456000.5,3980000.25,-57.5\n456001.5 , 3980001.25 , -57.75 // note\n456002\t3980002\t-58\n";
    let back = cloud::read_xyz_str(Path::new("m.txt"), text).unwrap();
    assert_eq!(
        back.positions,
        vec![
            [456000.5, 3980000.25, -57.5],
            [456001.5, 3980001.25, -57.75],
            [456002.0, 3980002.0, -58.0]
        ]
    );
    assert!(back.colours.is_none());
    let frac =
        cloud::read_xyz_str(Path::new("c.txt"), "0 0 0 1.0 0.5 0.0\n1 1 1 0.0 0.0 1.0\n").unwrap();
    assert_eq!(frac.colours.unwrap(), vec![[255, 128, 0], [0, 0, 255]]);
}

fn header(format: &str, extra: &str, n: usize) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment made by a PG package\nelement camera 1\nproperty float cx\nproperty list uchar int ids\nelement vertex {n}\nproperty float x\nproperty float y\nproperty double z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n{extra}element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

#[test]
fn ply_binary_both_endians_and_ascii_with_skipped_elements() {
    let pts = [[1.5f32, -2.25, 3.125], [4.0, 5.0, -6.5]];
    for (format, le) in [("binary_little_endian", true), ("binary_big_endian", false)] {
        let mut b = header(format, "property short quality\n", 2).into_bytes();
        let f32b = |v: f32| if le { v.to_le_bytes() } else { v.to_be_bytes() };
        // camera: cx + list of 2 ints
        b.extend_from_slice(&f32b(9.0));
        b.push(2);
        b.extend_from_slice(&[0u8; 8]);
        for (i, p) in pts.iter().enumerate() {
            b.extend_from_slice(&f32b(p[0]));
            b.extend_from_slice(&f32b(p[1]));
            b.extend_from_slice(&if le {
                (p[2] as f64).to_le_bytes()
            } else {
                (p[2] as f64).to_be_bytes()
            });
            for v in [0.0f32, 0.0, 1.0] {
                b.extend_from_slice(&f32b(v));
            }
            b.extend_from_slice(&[10 * i as u8, 20, 30, 255]);
            b.extend_from_slice(&if le { (7i16).to_le_bytes() } else { (7i16).to_be_bytes() });
        }
        let c = cloud::read_ply_bytes(Path::new("m.ply"), &b).unwrap();
        assert_eq!(c.positions, vec![[1.5, -2.25, 3.125], [4.0, 5.0, -6.5]]);
        assert_eq!(c.colours.as_deref().unwrap(), &[[0, 20, 30], [10, 20, 30]]);
        assert_eq!(c.normals.as_deref().unwrap()[1], [0.0, 0.0, 1.0]);
        assert_eq!(c.attribute("quality").unwrap().values, vec![7.0, 7.0]);
    }
    let mut a = header("ascii", "", 2);
    a.push_str(
        "9 2 0 1\n1.5 -2.25 3.125 0 0 1 0 20 30 255\n4 5 -6.5 0 0 1 10 20 30 255\n3 0 1 2\n",
    );
    let c = cloud::read_ply_bytes(Path::new("m.ply"), a.as_bytes()).unwrap();
    assert_eq!(c.positions[1], [4.0, 5.0, -6.5]);
}

fn parse_error(e: CloudError) -> (String, Location, String) {
    match e {
        CloudError::Parse { path, at, reason } => (path.display().to_string(), at, reason),
        other => panic!("expected a parse error, got {other}"),
    }
}

#[test]
fn bad_files_name_file_and_line_or_offset() {
    // Truncated binary PLY: the error gives the byte offset of the missing vertex.
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    let body = b.len() as u64;
    b.extend_from_slice(&[0u8; 12 * 2 + 5]);
    let (file, at, reason) =
        parse_error(cloud::read_ply_bytes(Path::new("wreck.ply"), &b).unwrap_err());
    assert_eq!(file, "wreck.ply");
    assert_eq!(at, Location::Offset(body + 24), "{reason}");

    // Unknown property type on header line 4.
    let h = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n";
    let (_, at, _) = parse_error(cloud::read_ply_bytes(Path::new("m.ply"), h).unwrap_err());
    assert_eq!(at, Location::Line(4));

    // ASCII PLY with a bad number on file line 8.
    let a = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n1 2 x3\n";
    let (_, at, reason) = parse_error(cloud::read_ply_bytes(Path::new("m.ply"), a).unwrap_err());
    assert_eq!(at, Location::Line(9), "{reason}");

    // XYZ with two columns on line 3.
    let (file, at, _) =
        parse_error(cloud::read_xyz_str(Path::new("mbes.xyz"), "1 2 3\n\n4 5\n").unwrap_err());
    assert_eq!((file.as_str(), at), ("mbes.xyz", Location::Line(3)));
    let (_, at, _) =
        parse_error(cloud::read_xyz_str(Path::new("mbes.xyz"), "1 2 3\n4 5 nope\n").unwrap_err());
    assert_eq!(at, Location::Line(2));

    // Not a PLY at all, and a missing file: both name the file.
    let (_, at, _) =
        parse_error(cloud::read_ply_bytes(Path::new("x.ply"), b"solid stl\n").unwrap_err());
    assert_eq!(at, Location::Line(1));
    let e = cloud::read_cloud(Path::new("/nonexistent/model.ply")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/model.ply"), "{e}");
    let e = cloud::read_cloud(Path::new("model.obj")).unwrap_err();
    assert!(matches!(e, CloudError::UnknownFormat { .. }));
    // A broken LAS names the file.
    let dir = tempfile::tempdir().unwrap();
    let las = dir.path().join("bad.las");
    std::fs::write(&las, b"LASF garbage").unwrap();
    let e = cloud::read_cloud(&las).unwrap_err();
    assert!(e.to_string().contains("bad.las"), "{e}");
}
