//! A point-cloud file of arbitrary bytes as PLY, XYZ and LAS/LAZ: never
//! panics, never allocates by a count the file cannot hold. The first byte
//! picks the reader.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_core::cloud;
use std::io::Cursor;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, data)) = data.split_first() else { return };
    match pick % 3 {
        0 => {
            let _ = cloud::read_ply_bytes(Path::new("fuzz.ply"), data);
        }
        1 => {
            let _ = cloud::read_xyz_str(Path::new("fuzz.xyz"), &String::from_utf8_lossy(data));
        }
        _ => {
            let len = data.len() as u64;
            let _ = cloud::read_las_from(Path::new("fuzz.las"), Cursor::new(data.to_vec()), len);
        }
    }
});
