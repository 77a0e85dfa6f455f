//! Point-cloud files whose headers lie: every count is checked against the
//! bytes the file can hold before anything is sized by it, and the error
//! names the file and the line or byte offset of the field.

use proptest::prelude::*;
use seafuse_core::cloud::{self, CloudError, Location, PointCloud};
use std::path::Path;

fn parse_error(e: CloudError) -> (Location, String) {
    match e {
        CloudError::Parse { at, reason, .. } => (at, reason),
        other => panic!("expected a parse error, got {other}"),
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

#[test]
fn ply_claiming_a_trillion_vertices_is_refused_at_its_header_line() {
    let dir = tempfile::tempdir().unwrap();
    for format in ["binary_little_endian", "binary_big_endian", "ascii"] {
        let mut bytes = format!(
            "ply\nformat {format} 1.0\ncomment lies\nelement vertex 1000000000000\n\
             property float x\nproperty float y\nproperty float z\nend_header\n"
        )
        .into_bytes();
        bytes.extend_from_slice(&[0u8; 120]);
        let body = bytes.len() as u64 - 120;
        let path = write(dir.path(), "bomb.ply", &bytes);
        let e = cloud::read_cloud(&path).unwrap_err();
        assert!(e.to_string().contains("bomb.ply"), "{e}");
        let (at, reason) = parse_error(e);
        assert_eq!(at, Location::Line(4), "{reason}");
        assert!(reason.contains("1000000000000 points"), "{reason}");
        // Under the documented maximum, the body is what refuses it.
        let under = String::from_utf8_lossy(&bytes).replace("1000000000000", "1000000000");
        let e = cloud::read_ply_bytes(Path::new("b.ply"), under.as_bytes()).unwrap_err();
        let (at, reason) = parse_error(e);
        let expected =
            if format == "ascii" { Location::Line(4) } else { Location::Offset(body - 3 + 120) };
        assert_eq!(at, expected, "{reason}");
        assert!(reason.contains("1000000000 items"), "{reason}");
    }
}

#[test]
fn ply_vertex_count_beyond_the_body_is_refused_even_when_small() {
    // 10 vertices of 12 bytes declared, 119 bytes present.
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n\
        property float x\nproperty float y\nproperty float z\nend_header\n"
        .to_vec();
    let body = bytes.len();
    bytes.extend_from_slice(&[0u8; 119]);
    let path = write(dir.path(), "short.ply", &bytes);
    let (at, reason) = parse_error(cloud::read_cloud(&path).unwrap_err());
    assert_eq!(at, Location::Offset(body as u64 + 108));
    assert!(reason.contains("item 9 of 10") && reason.contains("119 bytes"), "{reason}");
}

#[test]
fn ply_propertyless_element_of_billions_is_passed_in_one_step() {
    // Four billion items of nothing take no bytes: the vertices after them
    // are still found, and nothing iterates over the count.
    let dir = tempfile::tempdir().unwrap();
    for format in ["binary_little_endian", "ascii"] {
        let mut bytes = format!(
            "ply\nformat {format} 1.0\nelement nothing 4000000000\n\
             element vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
        )
        .into_bytes();
        if format == "ascii" {
            bytes.extend_from_slice(b"1 2 3\n4 5 6\n");
        } else {
            for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        let path = write(dir.path(), "empty.ply", &bytes);
        let cloud = cloud::read_cloud(&path).unwrap();
        assert_eq!(cloud.positions, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], "{format}");
    }
}

#[test]
fn ply_skipped_element_claiming_more_than_the_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = b"ply\nformat binary_little_endian 1.0\nelement face 4000000000\n\
        property list uchar int vertex_indices\nelement vertex 1\nproperty float x\n\
        property float y\nproperty float z\nend_header\n\x00\x00\x00\x00"
        .to_vec();
    let body = bytes.len() as u64 - 4;
    let path = write(dir.path(), "faces.ply", &bytes);
    let (at, reason) = parse_error(cloud::read_cloud(&path).unwrap_err());
    assert_eq!(at, Location::Offset(body + 4));
    assert!(reason.contains("element face"), "{reason}");
}

/// A LAS 1.2 header of 227 bytes for `points` points of format 0 (20 bytes).
fn las12_header(points: u32) -> Vec<u8> {
    let mut h = vec![0u8; 227];
    h[..4].copy_from_slice(b"LASF");
    h[24] = 1;
    h[25] = 2;
    h[94..96].copy_from_slice(&227u16.to_le_bytes());
    h[96..100].copy_from_slice(&227u32.to_le_bytes());
    h[104] = 0;
    h[105..107].copy_from_slice(&20u16.to_le_bytes());
    h[107..111].copy_from_slice(&points.to_le_bytes());
    for k in 0..3 {
        h[131 + 8 * k..139 + 8 * k].copy_from_slice(&0.001f64.to_le_bytes());
    }
    h
}

#[test]
fn las_claiming_four_billion_points_is_refused_at_the_count_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = las12_header(u32::MAX);
    bytes.extend_from_slice(&[0u8; 60]);
    assert_eq!(bytes.len(), 287);
    let path = write(dir.path(), "bomb.las", &bytes);
    let e = cloud::read_cloud(&path).unwrap_err();
    assert!(e.to_string().contains("bomb.las"), "{e}");
    let (at, reason) = parse_error(e);
    assert_eq!(at, Location::Offset(107));
    assert!(reason.contains("4294967295 points"), "{reason}");
    // The same header with the count the body holds reads.
    let mut bytes = las12_header(3);
    bytes.extend_from_slice(&[0u8; 60]);
    let path = write(dir.path(), "three.las", &bytes);
    assert_eq!(cloud::read_cloud(&path).unwrap().len(), 3);
}

#[test]
fn las14_extended_vlr_longer_than_the_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("real.las");
    let c = PointCloud::from_positions(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    cloud::write_cloud(&path, &c, None).unwrap();
    // Turn the written 1.2 file into a 1.4 one whose header grew to 375
    // bytes, with one EVLR at the end claiming 2^60 bytes.
    let old = std::fs::read(&path).unwrap();
    let old_size = u16::from_le_bytes([old[94], old[95]]) as usize;
    let mut bytes = old[..old_size].to_vec();
    bytes.resize(375, 0);
    bytes[25] = 4;
    bytes[94..96].copy_from_slice(&375u16.to_le_bytes());
    let grow = (375 - old_size) as u32;
    let offset = u32::from_le_bytes(old[96..100].try_into().unwrap()) + grow;
    bytes[96..100].copy_from_slice(&offset.to_le_bytes());
    bytes[247..255].copy_from_slice(&2u64.to_le_bytes());
    bytes.extend_from_slice(&old[old_size..]);
    let evlr_at = bytes.len() as u64;
    bytes[235..243].copy_from_slice(&evlr_at.to_le_bytes());
    bytes[243..247].copy_from_slice(&1u32.to_le_bytes());
    let mut evlr = vec![0u8; 60];
    evlr[20..28].copy_from_slice(&(1u64 << 60).to_le_bytes());
    bytes.extend_from_slice(&evlr);
    let path = write(dir.path(), "evlr.las", &bytes);
    let (at, reason) = parse_error(cloud::read_cloud(&path).unwrap_err());
    assert_eq!(at, Location::Offset(evlr_at + 20));
    assert!(reason.contains("extended VLR"), "{reason}");
}

#[test]
fn laz_chunk_table_claiming_billions_of_chunks_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("real.laz");
    let c = PointCloud::from_positions((0..1000).map(|i| [i as f64, 0.5, -2.0]).collect());
    cloud::write_cloud(&path, &c, None).unwrap();
    assert_eq!(cloud::read_cloud(&path).unwrap().len(), 1000);
    let mut bytes = std::fs::read(&path).unwrap();
    let data = u32::from_le_bytes(bytes[96..100].try_into().unwrap()) as usize;
    let table = i64::from_le_bytes(bytes[data..data + 8].try_into().unwrap()) as usize;
    bytes[table + 4..table + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    let path = write(dir.path(), "chunks.laz", &bytes);
    let (at, reason) = parse_error(cloud::read_cloud(&path).unwrap_err());
    assert_eq!(at, Location::Offset(table as u64 + 4));
    assert!(reason.contains("4294967295 chunks"), "{reason}");
}

#[test]
fn las14_version_with_a_short_header_size_is_checked_by_its_wide_count() {
    // Found by fuzzing: version 1.4 with a 227-byte header size; the las
    // crate still reads the 64-bit count, which overflowed its arithmetic.
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = las12_header(0);
    bytes[25] = 4;
    bytes.resize(375, 0);
    bytes[247..255].copy_from_slice(&u64::MAX.to_le_bytes());
    let path = write(dir.path(), "wide.las", &bytes);
    let (at, reason) = parse_error(cloud::read_cloud(&path).unwrap_err());
    assert_eq!(at, Location::Offset(247), "{reason}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Any element count in any header either reads or fails with a parse
    /// error; it never allocates by the count (the test would abort).
    #[test]
    fn ply_counts_never_size_an_allocation(count in any::<u64>(), body in 0usize..64, ascii in any::<bool>()) {
        let format = if ascii { "ascii" } else { "binary_little_endian" };
        let mut bytes = format!(
            "ply\nformat {format} 1.0\nelement vertex {count}\nproperty double x\n\
             property double y\nproperty double z\nproperty uchar flags\nend_header\n"
        )
        .into_bytes();
        bytes.extend(std::iter::repeat_n(b'1', body));
        let _ = cloud::read_ply_bytes(Path::new("p.ply"), &bytes);
    }

    #[test]
    fn las_header_fields_never_size_an_allocation(
        points in any::<u32>(), header_size in any::<u16>(), offset in any::<u32>(),
        vlrs in any::<u32>(), tail in 0usize..200,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let mut bytes = las12_header(points);
        bytes[94..96].copy_from_slice(&header_size.to_le_bytes());
        bytes[96..100].copy_from_slice(&offset.to_le_bytes());
        bytes[100..104].copy_from_slice(&vlrs.to_le_bytes());
        bytes.resize(227 + tail, 7);
        let path = write(dir.path(), "p.las", &bytes);
        let _ = cloud::read_cloud(&path);
    }
}

/// `cloud_point_count` reads only the header yet refuses what a full read
/// refuses there, and agrees with a full read's count on good files.
#[test]
fn header_point_count_agrees_with_a_full_read() {
    let dir = tempfile::tempdir().unwrap();
    let good = PointCloud::from_positions((0..37).map(|i| [f64::from(i), 2.0, -3.0]).collect());
    for name in ["m.ply", "m.las", "m.laz", "m.xyz"] {
        let path = dir.path().join(name);
        cloud::write_cloud(&path, &good, None).unwrap();
        assert_eq!(cloud::cloud_point_count(&path).unwrap(), 37, "{name}");
    }
    let bomb = write(
        dir.path(),
        "bomb.ply",
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n\
          property float y\nproperty float z\nend_header\n\0\0\0\0",
    );
    let (at, reason) = parse_error(cloud::cloud_point_count(&bomb).unwrap_err());
    assert!(reason.contains("file ends inside element vertex"), "{at}: {reason}");
    let no_z = write(
        dir.path(),
        "flat.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
    );
    let full = cloud::read_cloud(&no_z).unwrap_err().to_string();
    assert_eq!(cloud::cloud_point_count(&no_z).unwrap_err().to_string(), full);
    let las = write(dir.path(), "lie.las", &las12_header(4_000_000));
    assert!(cloud::cloud_point_count(&las).is_err());
    let missing = dir.path().join("none.ply");
    assert!(matches!(cloud::cloud_point_count(&missing), Err(CloudError::Io { .. })));
}
