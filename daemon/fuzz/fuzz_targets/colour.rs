//! The colouring's readers of outside files: Metashape camera XML, COLMAP
//! `cameras.txt` and `images.txt`, and the photographs (JPEG, PNG). Never
//! panics, never allocates by a count or an image size the input claims.
//! The first byte picks the reader.
#![no_main]

use libfuzzer_sys::fuzz_target;
use seafuse_core::colour::colmap::{parse_cameras, parse_images};
use seafuse_core::colour::decode_image;
use seafuse_core::colour::metashape::parse_metashape;
use std::path::Path;

/// One camera of each model, for `images.txt` to refer to.
const CAMERAS: &str = "1 PINHOLE 640 480 500 510 320 240\n2 OPENCV 640 480 500 505 322 242 -0.1 0.02 0.001 -0.002\n";

fuzz_target!(|data: &[u8]| {
    let Some((&pick, data)) = data.split_first() else { return };
    let text = String::from_utf8_lossy(data);
    match pick % 4 {
        0 => {
            let _ = parse_metashape(Path::new("fuzz.xml"), &text);
        }
        1 => {
            let _ = parse_cameras(Path::new("cameras.txt"), &text);
        }
        2 => {
            if let Ok(cameras) = parse_cameras(Path::new("cameras.txt"), CAMERAS) {
                let _ = parse_images(Path::new("images.txt"), &text, &cameras);
            }
        }
        _ => {
            let _ = decode_image("fuzz.img", data);
        }
    }
});
