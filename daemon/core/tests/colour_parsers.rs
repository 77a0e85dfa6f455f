//! The camera parsers (Metashape XML, COLMAP text) and the image decoder:
//! what they read, and every way they refuse bad input, naming the file
//! and the field.

// Coordinates are compared axis by axis.
#![allow(clippy::needless_range_loop)]

use proptest::prelude::*;
use seafuse_core::colour::colmap::{parse_cameras, parse_colmap, parse_images};
use seafuse_core::colour::metashape::parse_metashape;
use seafuse_core::colour::{Distortion, RgbImage, decode_image, encode_png};
use std::path::Path;

const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<document version="1.5.0">
  <chunk label="Chunk 1" enabled="true">
    <sensors next_id="1">
      <sensor id="0" label="GoPro" type="frame">
        <resolution width="4000" height="3000"/>
        <calibration type="frame" class="initial">
          <resolution width="4000" height="3000"/>
          <f>2000</f>
        </calibration>
        <calibration type="frame" class="adjusted">
          <resolution width="4000" height="3000"/>
          <f>2100.5</f><cx>12.5</cx><cy>-8.25</cy><b1>3.5</b1><b2>-1.25</b2>
          <k1>-0.11</k1><k2>0.04</k2><k3>-0.006</k3><k4>0.0007</k4>
          <p1>0.0011</p1><p2>-0.0004</p2>
        </calibration>
      </sensor>
    </sensors>
    <components next_id="1" active_id="0">
      <component id="0" label="Component 1">
        <transform><rotation>1 0 0 0 1 0 0 0 1</rotation><translation>1 2 3</translation><scale>1</scale></transform>
      </component>
    </components>
    <cameras next_id="3" next_group_id="1">
      <group id="0" label="dive 1" type="folder">
        <camera id="0" sensor_id="0" component_id="0" label="IMG_0001">
          <transform>1 0 0 0 0 -1 0 0 0 0 -1 5 0 0 0 1</transform>
        </camera>
      </group>
      <camera id="1" sensor_id="0" label="IMG_0002"/>
      <camera id="2" sensor_id="0" label="IMG_0003">
        <transform>1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1</transform>
      </camera>
    </cameras>
    <transform>
      <rotation>0 -1 0 1 0 0 0 0 1</rotation>
      <translation>100 200 -50</translation>
      <scale>2</scale>
    </transform>
  </chunk>
</document>
"#;

fn xml_err(text: &str) -> String {
    match parse_metashape(Path::new("dive/cameras.xml"), text) {
        Ok(_) => panic!("accepted bad XML:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn assert_names(msg: &str, parts: &[&str]) {
    assert!(msg.contains("dive/cameras.xml") || msg.contains(".txt"), "no file in {msg:?}");
    for p in parts {
        assert!(msg.contains(p), "{msg:?} does not say {p:?}");
    }
}

#[test]
fn metashape_reads_sensor_groups_components_and_chunk() {
    let set = parse_metashape(Path::new("cameras.xml"), XML).unwrap();
    assert_eq!(set.cameras.len(), 2);
    assert_eq!(set.unaligned, vec!["IMG_0002".to_string()]);
    let c = &set.cameras[0];
    assert_eq!(c.label, "IMG_0001");
    let i = c.intrinsics;
    // The adjusted calibration, not the initial one.
    assert_eq!((i.width, i.height), (4000, 3000));
    assert_eq!((i.fx, i.fy, i.skew), (2104.0, 2100.5, -1.25));
    assert_eq!((i.cx, i.cy), (2012.5, 1491.75));
    assert_eq!(i.distortion.radial, [-0.11, 0.04, -0.006, 0.0007]);
    // Metashape's P1/P2 are OpenCV's p2/p1.
    assert_eq!(i.distortion.tangential, [-0.0004, 0.0011]);
    // Centre: component moves (0,0,5) to (1,2,8), the chunk rotates it by
    // 90° about z, scales by 2 and offsets.
    let want = [100.0 - 4.0, 200.0 + 2.0, -50.0 + 16.0];
    for k in 0..3 {
        assert!((c.pose.centre[k] - want[k]).abs() < 1e-9, "{:?}", c.pose.centre);
    }
    // The camera looks down (-z in the chunk, still -z after a yaw).
    let axis = c.pose.to_world_direction([0.0, 0.0, 1.0]);
    assert!((axis[2] + 1.0).abs() < 1e-9, "{axis:?}");
}

/// Metashape's frame model, written out from its manual, against the import.
#[test]
fn metashape_projection_matches_its_formula() {
    let set = parse_metashape(Path::new("cameras.xml"), XML).unwrap();
    let i = set.cameras[0].intrinsics;
    let (f, cx, cy, b1, b2) = (2100.5, 12.5, -8.25, 3.5, -1.25);
    let (k1, k2, k3, k4, p1, p2) = (-0.11, 0.04, -0.006, 0.0007, 0.0011, -0.0004);
    for p in [[0.3, -0.2, 1.0], [-0.45, 0.3, 1.2], [0.01, 0.02, 3.0]] {
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        let r2: f64 = x * x + y * y;
        let rad = 1.0 + k1 * r2 + k2 * r2.powi(2) + k3 * r2.powi(3) + k4 * r2.powi(4);
        let xd = x * rad + p1 * (r2 + 2.0 * x * x) + 2.0 * p2 * x * y;
        let yd = y * rad + p2 * (r2 + 2.0 * y * y) + 2.0 * p1 * x * y;
        let u = 2000.0 + cx + xd * f + xd * b1 + yd * b2;
        let v = 1500.0 + cy + yd * f;
        let (pu, pv) = i.project(p).unwrap();
        assert!((pu - u).abs() < 1e-9 && (pv - v).abs() < 1e-9, "{pu},{pv} vs {u},{v}");
        let ray = i.ray(pu, pv).unwrap();
        assert!((ray[0] - x).abs() < 1e-9 && (ray[1] - y).abs() < 1e-9);
    }
}

#[test]
fn metashape_refuses_bad_documents_naming_the_field() {
    assert_names(&xml_err("<document><chunk>"), &["XML", "well-formed"]);
    assert_names(&xml_err("<foo/>"), &["root element", "<foo>"]);
    assert_names(&xml_err("<document/>"), &["<chunk>"]);
    let no_sensors =
        XML.replace("<sensors next_id=\"1\">", "<nosensors>").replace("</sensors>", "</nosensors>");
    assert_names(&xml_err(&no_sensors), &["<sensors>"]);
    let no_cal = XML.replace("<calibration", "<calib").replace("</calibration>", "</calib>");
    assert_names(&xml_err(&no_cal), &["sensor \"0\"", "<calibration>"]);
    assert_names(&xml_err(&XML.replace("<f>2100.5</f>", "")), &["sensor \"0\"", "<f>"]);
    assert_names(&xml_err(&XML.replace("<f>2100.5</f>", "<f>2l00</f>")), &["<f>", "\"2l00\""]);
    assert_names(&xml_err(&XML.replace("<k2>0.04</k2>", "<k2>NaN</k2>")), &["<k2>", "finite"]);
    assert_names(&xml_err(&XML.replace("<f>2100.5</f>", "<f>-3</f>")), &["<calibration>", "focal"]);
    assert_names(&xml_err(&XML.replace("width=\"4000\"", "width=\"-4\"")), &["<resolution> width"]);
    assert_names(&xml_err(&XML.replace(" label=\"IMG_0001\"", "")), &["camera", "no label"]);
    assert_names(
        &xml_err(&XML.replace("sensor_id=\"0\" component_id", "component_id")),
        &["IMG_0001", "sensor_id"],
    );
    assert_names(
        &xml_err(&XML.replace("sensor_id=\"0\" component_id", "sensor_id=\"7\" component_id")),
        &["IMG_0001\" sensor_id", "\"7\""],
    );
    assert_names(
        &xml_err(&XML.replace("component_id=\"0\"", "component_id=\"4\"")),
        &["component_id", "\"4\""],
    );
    assert_names(
        &xml_err(&XML.replace("0 0 -1 5 0 0 0 1</transform>", "0 0 -1 5 0 0 0</transform>")),
        &["IMG_0001\" <transform>", "expected 16 numbers, found 15"],
    );
    assert_names(
        &xml_err(&XML.replace("0 0 -1 5 0 0 0 1</transform>", "0 0 -1 5 0 0 1 1</transform>")),
        &["IMG_0001\" <transform>", "last row"],
    );
    // A shear is no camera pose: the failure the survey met with exported rotations.
    assert_names(
        &xml_err(&XML.replace("1 0 0 0 0 -1 0 0 0 0 -1 5", "1 0.3 0 0 0 -1 0 0 0 0 -1 5")),
        &["IMG_0001\" <transform>", "not a rotation"],
    );
    assert_names(
        &xml_err(&XML.replace("<rotation>0 -1 0 1 0 0 0 0 1", "<rotation>0 -1 0 1 0 0 0 0 -1")),
        &["<chunk><transform> <rotation>", "reflection"],
    );
    assert_names(
        &xml_err(&XML.replace("<scale>2</scale>", "<scale>0</scale>")),
        &["<scale>", "not positive"],
    );
    assert_names(
        &xml_err(&XML.replace("<translation>100 200 -50", "<translation>100 200")),
        &["<translation>", "expected 3"],
    );
    let none_aligned = XML
        .replace("<transform>1 0 0", "<pose>1 0 0")
        .replace("0 0 0 1</transform>", "0 0 0 1</pose>");
    assert_names(&xml_err(&none_aligned), &["<cameras>", "no aligned camera"]);
}

const CAMERAS: &str = "# Camera list\n\
1 PINHOLE 640 480 500 510 320 240\n\
2 SIMPLE_RADIAL 640 480 500 321 241 -0.1\n\
3 OPENCV 640 480 500 505 322 242 -0.1 0.02 0.001 -0.002\n\
4 SIMPLE_PINHOLE 640 480 500 320 240\n\
5 RADIAL 640 480 500 320 240 -0.1 0.01\n\
6 FULL_OPENCV 640 480 500 505 320 240 -0.1 0.02 0.001 -0.002 0.003 0.01 0.002 0.0005\n";

const IMAGES: &str = "# Image list\n\
1 1 0 0 0 0 0 5 1 a.png\n\
10 20 0 -1\n\
2 0.7071067811865476 0 0.7071067811865476 0 1 2 3 3 dive 2/b.jpg\n\
\n";

fn colmap_err(cameras: &str, images: &str) -> String {
    match parse_colmap(
        Path::new("sparse/cameras.txt"),
        cameras,
        Path::new("sparse/images.txt"),
        images,
    ) {
        Ok(_) => panic!("accepted bad COLMAP model:\n{cameras}\n{images}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn colmap_reads_every_model_and_both_lines_per_image() {
    let cams = parse_cameras(Path::new("cameras.txt"), CAMERAS).unwrap();
    assert_eq!(cams.len(), 6);
    assert_eq!((cams[&1].fx, cams[&1].fy, cams[&1].cx, cams[&1].cy), (500.0, 510.0, 320.0, 240.0));
    assert_eq!(cams[&2].distortion.radial, [-0.1, 0.0, 0.0, 0.0]);
    assert_eq!(cams[&3].distortion.tangential, [0.001, -0.002]);
    assert_eq!(cams[&5].distortion.radial, [-0.1, 0.01, 0.0, 0.0]);
    let full = cams[&6].distortion;
    assert_eq!(full.radial, [-0.1, 0.02, 0.003, 0.0]);
    assert_eq!(full.rational, [0.01, 0.002, 0.0005]);
    let set = parse_images(Path::new("images.txt"), IMAGES, &cams).unwrap();
    assert_eq!(set.cameras.len(), 2);
    assert_eq!(set.cameras[0].pose.centre, [0.0, 0.0, -5.0]);
    assert_eq!(set.cameras[1].label, "dive 2/b.jpg");
    // A 90° turn about y: centre = −Rᵀt.
    let c = set.cameras[1].pose.centre;
    let want = [3.0, -2.0, -1.0];
    for k in 0..3 {
        assert!((c[k] - want[k]).abs() < 1e-9, "{c:?}");
    }
}

#[test]
fn colmap_opencv_projection_is_opencvs() {
    let cams = parse_cameras(Path::new("cameras.txt"), CAMERAS).unwrap();
    let i = cams[&3];
    let (x, y) = (0.2f64, -0.15f64);
    let r2 = x * x + y * y;
    let rad = 1.0 - 0.1 * r2 + 0.02 * r2 * r2;
    let xd = x * rad + 2.0 * 0.001 * x * y + -0.002 * (r2 + 2.0 * x * x);
    let yd = y * rad + 0.001 * (r2 + 2.0 * y * y) + 2.0 * -0.002 * x * y;
    let (u, v) = i.project([x, y, 1.0]).unwrap();
    assert!((u - (500.0 * xd + 322.0)).abs() < 1e-9 && (v - (505.0 * yd + 242.0)).abs() < 1e-9);
}

#[test]
fn colmap_refuses_bad_lines_naming_line_and_field() {
    let one = "1 PINHOLE 640 480 500 510 320 240\n";
    let img = "1 1 0 0 0 0 0 5 1 a.png\n\n";
    assert_names(
        &colmap_err("x PINHOLE 640 480 500 510 320 240\n", img),
        &["cameras.txt", "line 1, CAMERA_ID"],
    );
    assert_names(
        &colmap_err("1 FISHEYE 640 480 500\n", img),
        &["line 1, MODEL", "\"FISHEYE\"", "OPENCV"],
    );
    assert_names(&colmap_err("1 PINHOLE 640\n", img), &["line 1, HEIGHT", "missing"]);
    assert_names(
        &colmap_err("1 PINHOLE 640 480 500 510 320\n", img),
        &["line 1, PINHOLE parameter 4", "missing"],
    );
    assert_names(
        &colmap_err("1 PINHOLE 640 480 500 510 320 240 7\n", img),
        &["PARAMS", "one too many"],
    );
    assert_names(
        &colmap_err("1 PINHOLE 640 480 5e0x 510 320 240\n", img),
        &["parameter 1", "\"5e0x\""],
    );
    assert_names(
        &colmap_err("1 PINHOLE 640 480 inf 510 320 240\n", img),
        &["parameter 1", "finite"],
    );
    assert_names(&colmap_err("1 PINHOLE 640 480 0 510 320 240\n", img), &["line 1", "focal"]);
    assert_names(&colmap_err("1 PINHOLE 0 480 500 510 320 240\n", img), &["line 1", "empty"]);
    assert_names(&colmap_err(&format!("{one}{one}"), img), &["line 2, CAMERA_ID", "twice"]);
    assert_names(&colmap_err(one, "1 1 0 0 0 0 0 5 1\n"), &["images.txt", "line 1, NAME"]);
    assert_names(
        &colmap_err(one, "1 1 0 0 0 0 0 5 2 a.png\n"),
        &["line 1, CAMERA_ID", "no camera 2"],
    );
    assert_names(&colmap_err(one, "1 1 0 0 0 0 x 5 1 a.png\n"), &["line 1, TY"]);
    assert_names(&colmap_err(one, "1 2 0 0 0 0 0 5 1 a.png\n"), &["QW QX QY QZ", "norm 2"]);
    assert_names(&colmap_err(one, "# only comments\n"), &["images.txt", "no image"]);
    // The points line of one image is not read as the next image.
    assert_names(
        &colmap_err(one, "1 1 0 0 0 0 0 5 1 a.png\n1 2 3\n2 1 0 0 0 0 0 5 9 b.png\n"),
        &["line 3", "no camera 9"],
    );
}

proptest! {
    #[test]
    fn parsers_never_panic_on_any_text(text in "\\PC{0,400}") {
        let _ = parse_metashape(Path::new("f.xml"), &text);
        let _ = parse_cameras(Path::new("cameras.txt"), &text);
        let cams = parse_cameras(Path::new("cameras.txt"), CAMERAS).unwrap();
        let _ = parse_images(Path::new("images.txt"), &text, &cams);
    }

    #[test]
    fn parsers_never_panic_on_mutated_files(cut in 0usize..1400, byte in 0u8..128, at in 0usize..1400) {
        let mut x = XML.as_bytes().to_vec();
        x.truncate(cut.max(1));
        if let Some(b) = x.get_mut(at) { *b = byte; }
        let _ = parse_metashape(Path::new("f.xml"), &String::from_utf8_lossy(&x));
        let mut c = format!("{CAMERAS}{IMAGES}").into_bytes();
        let len = c.len();
        if let Some(b) = c.get_mut(at % len) { *b = byte; }
        let text = String::from_utf8_lossy(&c);
        let _ = parse_cameras(Path::new("cameras.txt"), &text);
    }

    /// Undistortion inverts distortion across a survey lens's field.
    #[test]
    fn distortion_round_trips(x in -0.6f64..0.6, y in -0.45f64..0.45, k1 in -0.2f64..0.1, k2 in -0.05f64..0.05, p1 in -0.002f64..0.002, p2 in -0.002f64..0.002) {
        let d = Distortion { radial: [k1, k2, 0.0, 0.0], rational: [0.0; 3], tangential: [p1, p2] };
        let (xd, yd) = d.apply(x, y);
        let (bx, by) = d.remove(xd, yd).unwrap();
        prop_assert!((bx - x).abs() < 1e-8 && (by - y).abs() < 1e-8);
    }
}

#[test]
fn images_decode_png_and_jpeg_and_refuse_others_by_name() {
    let img = RgbImage::new(4, 2, (0..24).map(|v| (v * 10) as u8).collect()).unwrap();
    let png = encode_png(&img).unwrap();
    assert_eq!(decode_image("a.png", &png).unwrap(), img);
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new(&mut jpeg)
        .encode(&[128u8; 8 * 8 * 3], 8, 8, image::ExtendedColorType::Rgb8)
        .unwrap();
    let j = decode_image("b.jpg", &jpeg).unwrap();
    assert_eq!((j.width, j.height), (8, 8));
    assert!(j.pixels.iter().all(|v| v.abs_diff(128) <= 2));
    let e = decode_image("c.jpg", b"hello").unwrap_err().to_string();
    assert!(e.starts_with("c.jpg: ") && e.contains("not a JPEG or PNG"), "{e}");
    let e = decode_image("d.bmp", b"BM\0\0\0\0\0\0\0\0\0\0\0\0").unwrap_err().to_string();
    assert!(e.contains("d.bmp") && e.contains("Bmp images are not read"), "{e}");
    let e = decode_image("e.png", &png[..png.len() / 2]).unwrap_err().to_string();
    assert!(e.contains("e.png") && e.contains("cannot decode"), "{e}");
    // A PNG header claiming 1,000,000 × 1,000,000 pixels is refused before allocation.
    let mut huge = png.clone();
    huge[16..20].copy_from_slice(&1_000_000u32.to_be_bytes());
    huge[20..24].copy_from_slice(&1_000_000u32.to_be_bytes());
    let crc = crc32(&huge[12..29]);
    huge[29..33].copy_from_slice(&crc.to_be_bytes());
    let e = decode_image("f.png", &huge).unwrap_err().to_string();
    assert!(e.contains("f.png") && e.contains("more than 100000000"), "{e}");
}

/// Found by the `colour` fuzz target (which builds the PNG reader without its
/// checksums; the checksum is mended here): each side within the limit, the
/// product twice the limit, in 63 bytes.
#[test]
fn images_refuse_a_header_whose_sides_pass_but_whose_area_does_not() {
    let mut png = *b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\x04\0\0\0\0\0\0\x03\x08\x02\0\0\0;\x969\x91\0\0\0+IDATx\x9c\r\xc71\x01\x000\x0c\x02\xc1S\x929\"END\xaeB`\x82";
    let crc = crc32(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    let e = decode_image("g.png", &png).unwrap_err().to_string();
    assert!(e.contains("g.png") && e.contains("67108864 × 3"), "{e}");
}

/// A 16-bit RGBA header within the pixel limit still asks for 480 MB.
#[test]
fn images_refuse_deep_samples_past_the_decoded_size() {
    let img = RgbImage::new(1, 1, vec![1, 2, 3]).unwrap();
    let mut png = encode_png(&img).unwrap();
    png[16..20].copy_from_slice(&8000u32.to_be_bytes());
    png[20..24].copy_from_slice(&7500u32.to_be_bytes());
    png[24] = 16;
    png[25] = 6;
    let crc = crc32(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    let e = decode_image("h.png", &png).unwrap_err().to_string();
    assert!(e.contains("h.png") && e.contains("480000000 bytes"), "{e}");
}

/// The PNG chunk checksum (CRC-32, ISO 3309), so that the crafted header is
/// refused for its size and not for a bad checksum.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

#[test]
fn sampling_interpolates_between_pixel_centres() {
    let img = RgbImage::new(2, 1, vec![0, 0, 0, 100, 200, 50]).unwrap();
    assert_eq!(img.sample(0.5, 0.5), Some([0.0, 0.0, 0.0]));
    assert_eq!(img.sample(1.0, 0.5), Some([50.0, 100.0, 25.0]));
    assert_eq!(img.sample(1.9, 0.2), Some([100.0, 200.0, 50.0]));
    assert_eq!(img.sample(2.0, 0.5), None);
    assert_eq!(img.sample(-0.1, 0.5), None);
}

#[test]
fn transparent_pixels_are_masked_and_give_no_colour() {
    use image::ImageEncoder;
    let img = RgbImage::new(3, 1, vec![10, 20, 30, 40, 50, 60, 70, 80, 90])
        .unwrap()
        .with_mask(vec![false, false, true])
        .unwrap();
    let png = encode_png(&img).unwrap();
    let back = decode_image("masked.png", &png).unwrap();
    assert_eq!(back, img);
    assert_eq!(back.sample(1.0, 0.5), Some([25.0, 35.0, 45.0]));
    // Interpolating towards the masked pixel would blend in what is not there.
    assert_eq!(back.sample(2.0, 0.5), None);
    assert_eq!(back.sample(2.9, 0.5), None);
    // On the centre of a pixel beside the mask the masked one weighs nothing.
    assert_eq!(back.sample(1.5, 0.5), Some([40.0, 50.0, 60.0]));
    assert!(img.clone().with_mask(vec![true]).is_none());
    // An opaque alpha channel masks nothing.
    let mut rgba = Vec::new();
    image::codecs::png::PngEncoder::new(&mut rgba)
        .write_image(&[1, 2, 3, 255, 4, 5, 6, 200], 2, 1, image::ExtendedColorType::Rgba8)
        .unwrap();
    let opaque = decode_image("opaque.png", &rgba).unwrap();
    assert!(opaque.masked.is_empty());
    assert_eq!(opaque.sample(1.0, 0.5), Some([2.5, 3.5, 4.5]));
}
