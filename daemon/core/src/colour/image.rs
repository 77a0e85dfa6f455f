//! Photographs: decoded (JPEG or PNG, by the `image` crate) one at a time
//! into 8-bit RGB with a mask from any alpha channel, and sampled between
//! pixels. The colouring asks an
//! [`ImageSource`] for each camera's photograph in turn and drops it before
//! asking for the next, so memory holds one image whatever the dive's count.

use super::camera::Camera;
use image::ImageDecoder;
use std::io::Cursor;

/// The largest photograph accepted: 100 megapixels (a 24-MP survey camera
/// with room to spare); a header that claims more is refused before its
/// pixels are allocated.
pub const MAX_IMAGE_PIXELS: u64 = 100_000_000;

/// The largest decoded pixel buffer: an 8-bit RGB photograph of
/// [`MAX_IMAGE_PIXELS`]. Deeper samples or an alpha channel lower the pixel
/// count accepted (a 16-bit RGB photograph up to 50 MP), so that no single
/// allocation a header asks for passes 300 MB however the file lies.
pub const MAX_DECODED_BYTES: u64 = 3 * MAX_IMAGE_PIXELS;

/// What the decoders may allocate besides the pixels (rows, Huffman
/// tables, the deflate window).
const DECODER_WORKING_BYTES: u64 = 64 << 20;

/// Why a photograph could not be used, naming it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name}: {reason}")]
pub struct ImageError {
    pub name: String,
    pub reason: String,
}

/// An 8-bit RGB image, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    /// `3 · width · height` bytes.
    pub pixels: Vec<u8>,
    /// One per pixel, `true` where the photograph shows nothing to colour
    /// from: a PNG's transparent pixels, as Metashape and COLMAP masks mark
    /// open water, a diver's fin or a strobe's glare. Empty: none masked.
    pub masked: Vec<bool>,
}

impl RgbImage {
    /// An image of `pixels`, which must hold `3 · width · height` bytes.
    pub fn new(width: u32, height: u32, pixels: Vec<u8>) -> Option<Self> {
        let want = 3 * u64::from(width) * u64::from(height);
        (pixels.len() as u64 == want).then_some(RgbImage {
            width,
            height,
            pixels,
            masked: Vec::new(),
        })
    }

    /// The image with `masked` (one per pixel, see the field) as its mask.
    pub fn with_mask(self, masked: Vec<bool>) -> Option<Self> {
        let want = u64::from(self.width) * u64::from(self.height);
        (masked.len() as u64 == want).then_some(RgbImage { masked, ..self })
    }

    fn is_masked(&self, x: u32, y: u32) -> bool {
        let i = y as usize * self.width as usize + x as usize;
        self.masked.get(i).copied().unwrap_or(false)
    }

    fn at(&self, x: u32, y: u32) -> [f64; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        match self.pixels.get(i..i + 3) {
            Some(p) => [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])],
            None => [0.0; 3],
        }
    }

    /// The colour at pixel coordinates `(u, v)` (corner convention: pixel
    /// (i, j) is centred on (i + 0.5, j + 0.5)), interpolated between the
    /// four nearest pixels; `None` outside the image or where any of the
    /// four is masked.
    pub fn sample(&self, u: f64, v: f64) -> Option<[f64; 3]> {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if !(u >= 0.0 && v >= 0.0 && u < w && v < h) || self.width == 0 || self.height == 0 {
            return None;
        }
        let x = (u - 0.5).clamp(0.0, w - 1.0);
        let y = (v - 0.5).clamp(0.0, h - 1.0);
        let (x0, y0) = (x.floor() as u32, y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
        // Only neighbours that weigh in: a sample on a pixel centre next to
        // a mask, or on the image's edge, still has its colour.
        let weighted = [
            (x0, y0, (1.0 - fx) * (1.0 - fy)),
            (x1, y0, fx * (1.0 - fy)),
            (x0, y1, (1.0 - fx) * fy),
            (x1, y1, fx * fy),
        ];
        if !self.masked.is_empty()
            && weighted.iter().any(|&(x, y, w)| w > 0.0 && self.is_masked(x, y))
        {
            return None;
        }
        let (a, b, c, d) = (self.at(x0, y0), self.at(x1, y0), self.at(x0, y1), self.at(x1, y1));
        Some([0, 1, 2].map(|k| {
            (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
        }))
    }
}

/// Hands out each camera's photograph, one at a time: a folder of the
/// divers' files ashore, frames held in memory in tests, or (later) the
/// vehicle's own camera.
pub trait ImageSource {
    /// The photograph of `camera`; `Ok(None)` when there is none to be had.
    fn image(&mut self, camera: &Camera) -> Result<Option<RgbImage>, ImageError>;
}

/// Decodes a JPEG or PNG file's bytes (the format from its content) into
/// RGB, its transparent pixels (alpha under half) masked. `name` names it in
/// errors.
pub fn decode_image(name: &str, bytes: &[u8]) -> Result<RgbImage, ImageError> {
    let err = |reason: String| ImageError { name: name.to_string(), reason };
    let reader = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| err(format!("cannot read: {e}")))?;
    match reader.format() {
        Some(image::ImageFormat::Jpeg | image::ImageFormat::Png) => {}
        Some(other) => return Err(err(format!("{other:?} images are not read (JPEG or PNG)"))),
        None => return Err(err("not a JPEG or PNG image".into())),
    }
    let mut limits = image::Limits::default();
    let side = u32::try_from(MAX_IMAGE_PIXELS).unwrap_or(u32::MAX);
    limits.max_image_width = Some(side);
    limits.max_image_height = Some(side);
    limits.max_alloc = Some(MAX_DECODED_BYTES + DECODER_WORKING_BYTES);
    let mut reader = reader;
    reader.limits(limits);
    // The header alone is read first, so that a claimed size is refused,
    // naming it, before any pixel buffer exists.
    let decoder = reader.into_decoder().map_err(|e| err(format!("cannot read the header: {e}")))?;
    let (width, height) = decoder.dimensions();
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(err(format!(
            "{width} × {height} = {pixels} pixels is more than {MAX_IMAGE_PIXELS}"
        )));
    }
    if decoder.total_bytes() > MAX_DECODED_BYTES {
        return Err(err(format!(
            "{width} × {height} pixels of {:?} decode to {} bytes, more than {MAX_DECODED_BYTES}",
            decoder.color_type(),
            decoder.total_bytes()
        )));
    }
    let decoded = image::DynamicImage::from_decoder(decoder)
        .map_err(|e| err(format!("cannot decode: {e}")))?;
    let wrong = || err("decoded to the wrong size".into());
    if !decoded.color().has_alpha() {
        let rgb = decoded.into_rgb8();
        let (width, height) = rgb.dimensions();
        return RgbImage::new(width, height, rgb.into_raw()).ok_or_else(wrong);
    }
    let rgba = decoded.into_rgba8();
    let (width, height) = rgba.dimensions();
    let raw = rgba.into_raw();
    let masked: Vec<bool> = raw.chunks_exact(4).map(|p| p[3] < 128).collect();
    let rgb = raw.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let image = RgbImage::new(width, height, rgb).ok_or_else(wrong)?;
    // An alpha channel that masks nothing is no mask.
    if !masked.contains(&true) {
        return Ok(image);
    }
    image.with_mask(masked).ok_or_else(wrong)
}

/// PNG bytes of an image (the photographs a simulation writes); RGBA with
/// the masked pixels transparent when it has a mask.
pub fn encode_png(image: &RgbImage) -> Result<Vec<u8>, ImageError> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    let png = image::codecs::png::PngEncoder::new(&mut out);
    let written = if image.masked.is_empty() {
        png.write_image(&image.pixels, image.width, image.height, image::ExtendedColorType::Rgb8)
    } else {
        let rgba: Vec<u8> = image
            .pixels
            .chunks_exact(3)
            .zip(&image.masked)
            .flat_map(|(p, &m)| [p[0], p[1], p[2], if m { 0 } else { 255 }])
            .collect();
        png.write_image(&rgba, image.width, image.height, image::ExtendedColorType::Rgba8)
    };
    written.map_err(|e| ImageError { name: "png".into(), reason: e.to_string() })?;
    Ok(out)
}
