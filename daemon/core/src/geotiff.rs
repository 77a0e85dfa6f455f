//! A tiled, deflate-compressed GeoTIFF of `f32` bands on a UTM grid, as
//! GDAL, QGIS and the hydrographic packages read it.
//!
//! Written here rather than through the `tiff` crate: its encoder writes
//! strips only (no TileWidth/TileOffsets), and a GeoTIFF is the baseline
//! TIFF directory plus three GeoTIFF tags and GDAL's two (band names,
//! nodata), a fixed set that takes less code to write than to adapt. The
//! deflate itself is `flate2`. Classic TIFF (32-bit offsets): files up to
//! 4 GiB, a 0.1 m grid of 6 bands over 10 km²; larger is refused.
//!
//! Layout: one image directory, planar configuration 2 (each band its own
//! tiles, so a reader of one band reads only its tiles), 256 × 256 tiles,
//! GeoKeys: projected, pixel is area, `ProjectedCSTypeGeoKey` = the EPSG
//! code, and the vertical CRS (EPSG 5829, instantaneous water level,
//! metres).

use crate::crs::{UtmZone, WATER_LEVEL_HEIGHT_EPSG};
use flate2::Compression;
use flate2::write::ZlibEncoder;
use std::io::{Seek, SeekFrom, Write};

/// Tile side, pixels.
pub const TILE: u32 = 256;

/// Most pixels per band a raster may have: 256 Mi, 1.6 km square at
/// 0.1 m (a wreck site is a few hundred metres). Every tile is compressed
/// even when empty, so the bound is on the work as much as on the 4 GiB a
/// classic TIFF can hold; a larger area wants a coarser cell.
pub const MAX_PIXELS: u64 = 1 << 28;

/// The nodata value of every band: BAG's, so a `gdal_translate -of BAG`
/// keeps it as it is.
pub const NODATA: f32 = 1_000_000.0;

#[derive(Debug, thiserror::Error)]
pub enum GeoTiffError {
    #[error("write failed")]
    Io(#[from] std::io::Error),
    #[error("EPSG:{0} is not a WGS 84 / UTM zone")]
    NotUtm(u32),
    #[error("the raster is empty ({0} × {1} pixels)")]
    Empty(u32, u32),
    #[error(
        "the GeoTIFF would pass 256 Mi cells per band or 4 GiB, the classic TIFF limit (use a larger --cell)"
    )]
    TooLarge,
    #[error("{0} bands: a GeoTIFF here holds 1 to 16")]
    Bands(usize),
}

/// What the raster is and where it sits.
#[derive(Debug, Clone)]
pub struct Raster {
    pub width: u32,
    pub height: u32,
    /// Easting and northing of the top-left corner of the top-left pixel.
    pub top_left: [f64; 2],
    /// Pixel size, m (square).
    pub pixel_m: f64,
    pub epsg: u32,
    /// Band names (GDAL band descriptions) and units.
    pub bands: Vec<(String, String)>,
}

const ASCII: u16 = 2;
const SHORT: u16 = 3;
const LONG: u16 = 4;
const DOUBLE: u16 = 12;

struct Entry {
    tag: u16,
    kind: u16,
    count: u32,
    data: Vec<u8>,
}

fn shorts(tag: u16, v: &[u16]) -> Entry {
    Entry {
        tag,
        kind: SHORT,
        count: v.len() as u32,
        data: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn longs(tag: u16, v: &[u32]) -> Entry {
    Entry {
        tag,
        kind: LONG,
        count: v.len() as u32,
        data: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn doubles(tag: u16, v: &[f64]) -> Entry {
    Entry {
        tag,
        kind: DOUBLE,
        count: v.len() as u32,
        data: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn ascii(tag: u16, s: &str) -> Entry {
    let mut data = s.as_bytes().to_vec();
    data.push(0);
    Entry { tag, kind: ASCII, count: data.len() as u32, data }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Writes the raster: `pixel(band, column, row)` gives each value (row 0
/// is the northern edge), [`NODATA`] where there is none. Pixels are asked
/// for one tile at a time, every band of a tile together, so a caller
/// computing a cell's values once per tile wastes little.
pub fn write<W, F>(out: &mut W, raster: &Raster, mut tile_values: F) -> Result<(), GeoTiffError>
where
    W: Write + Seek,
    F: FnMut(u32, u32, &mut [Vec<f32>]),
{
    let zone = UtmZone::from_epsg(raster.epsg).ok_or(GeoTiffError::NotUtm(raster.epsg))?;
    if raster.width == 0 || raster.height == 0 {
        return Err(GeoTiffError::Empty(raster.width, raster.height));
    }
    let bands = raster.bands.len();
    if !(1..=16).contains(&bands) {
        return Err(GeoTiffError::Bands(bands));
    }
    // A raster past MAX_PIXELS (a stray sounding kilometres off the site)
    // is refused before any tile is compressed.
    if u64::from(raster.width) * u64::from(raster.height) > MAX_PIXELS {
        return Err(GeoTiffError::TooLarge);
    }
    let across = raster.width.div_ceil(TILE);
    let down = raster.height.div_ceil(TILE);
    let per_band =
        usize::try_from(u64::from(across) * u64::from(down)).map_err(|_| GeoTiffError::TooLarge)?;
    let mut offsets = vec![0u32; per_band * bands];
    let mut counts = vec![0u32; per_band * bands];
    let start = out.stream_position()?;
    // Header; the directory's offset is patched in at the end.
    out.write_all(b"II\x2a\x00\x00\x00\x00\x00")?;
    let mut at = 8u64;
    let mut buffers: Vec<Vec<f32>> = vec![vec![NODATA; (TILE * TILE) as usize]; bands];
    let mut bytes = Vec::with_capacity((TILE * TILE * 4) as usize);
    for ty in 0..down {
        for tx in 0..across {
            for b in buffers.iter_mut() {
                b.fill(NODATA);
            }
            tile_values(tx * TILE, ty * TILE, &mut buffers);
            // Below `per_band`, which fits a usize.
            let t = (u64::from(ty) * u64::from(across) + u64::from(tx)) as usize;
            for (band, values) in buffers.iter().enumerate() {
                bytes.clear();
                bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
                let mut z = ZlibEncoder::new(Vec::new(), Compression::new(6));
                z.write_all(&bytes)?;
                let packed = z.finish()?;
                let i = band * per_band + t;
                offsets[i] = u32::try_from(at).map_err(|_| GeoTiffError::TooLarge)?;
                counts[i] = packed.len() as u32;
                out.write_all(&packed)?;
                at += packed.len() as u64;
            }
        }
    }
    if at % 2 == 1 {
        out.write_all(&[0])?;
        at += 1;
    }
    let spp = bands as u16;
    let citation = format!("{} + Instantaneous Water Level height|", zone.name());
    let geokeys: Vec<u16> = vec![
        1,
        1,
        0,
        6, // directory version, revision, key count
        1024,
        0,
        1,
        1, // GTModelType: projected
        1025,
        0,
        1,
        1, // GTRasterType: pixel is area
        1026,
        34737,
        citation.len() as u16,
        0, // GTCitation
        3072,
        0,
        1,
        zone.epsg() as u16, // ProjectedCSType
        4096,
        0,
        1,
        WATER_LEVEL_HEIGHT_EPSG as u16, // VerticalCSType
        4099,
        0,
        1,
        9001, // VerticalUnits: metre
    ];
    let mut meta = String::from("<GDALMetadata>");
    for (i, (name, unit)) in raster.bands.iter().enumerate() {
        meta.push_str(&format!(
            r#"<Item name="DESCRIPTION" sample="{i}" role="description">{}</Item><Item name="UNITTYPE" sample="{i}" role="unittype">{}</Item>"#,
            xml_escape(name),
            xml_escape(unit)
        ));
    }
    meta.push_str("</GDALMetadata>");
    let mut entries = vec![
        longs(256, &[raster.width]),
        longs(257, &[raster.height]),
        shorts(258, &vec![32; bands]),
        shorts(259, &[8]), // deflate (zlib)
        shorts(262, &[1]), // black is zero
        shorts(277, &[spp]),
        shorts(284, &[2]), // planar: one plane per band
        longs(322, &[TILE]),
        longs(323, &[TILE]),
        longs(324, &offsets),
        longs(325, &counts),
        shorts(339, &vec![3; bands]), // IEEE float
        doubles(33550, &[raster.pixel_m, raster.pixel_m, 0.0]),
        doubles(33922, &[0.0, 0.0, 0.0, raster.top_left[0], raster.top_left[1], 0.0]),
        shorts(34735, &geokeys),
        ascii(34737, &citation),
        ascii(42112, &meta),
        ascii(42113, &format!("{NODATA}")),
    ];
    if bands > 1 {
        entries.push(shorts(338, &vec![0; bands - 1])); // extra samples: unspecified
    }
    entries.sort_by_key(|e| e.tag);
    let ifd_at = write_directory(out, &mut at, &entries)?;
    out.seek(SeekFrom::Start(start + 4))?;
    out.write_all(&ifd_at.to_le_bytes())?;
    out.seek(SeekFrom::Start(start + at))?;
    out.flush()?;
    Ok(())
}

/// Writes the image directory at `*at` (offset from the file's start, even)
/// and its out-of-line values after it; returns where the directory is.
fn write_directory<W: Write>(
    out: &mut W,
    at: &mut u64,
    entries: &[Entry],
) -> Result<u32, GeoTiffError> {
    let ifd_at = *at;
    let ifd_len = 2 + 12 * entries.len() as u64 + 4;
    let mut extra_at = ifd_at + ifd_len;
    let mut ifd = Vec::with_capacity(ifd_len as usize);
    let mut extra = Vec::new();
    ifd.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for e in entries {
        ifd.extend_from_slice(&e.tag.to_le_bytes());
        ifd.extend_from_slice(&e.kind.to_le_bytes());
        ifd.extend_from_slice(&e.count.to_le_bytes());
        if e.data.len() <= 4 {
            let mut v = [0u8; 4];
            v[..e.data.len()].copy_from_slice(&e.data);
            ifd.extend_from_slice(&v);
        } else {
            let off = u32::try_from(extra_at).map_err(|_| GeoTiffError::TooLarge)?;
            ifd.extend_from_slice(&off.to_le_bytes());
            extra.extend_from_slice(&e.data);
            extra_at += e.data.len() as u64;
            if extra_at % 2 == 1 {
                extra.push(0);
                extra_at += 1;
            }
        }
    }
    ifd.extend_from_slice(&0u32.to_le_bytes()); // no next directory
    out.write_all(&ifd)?;
    out.write_all(&extra)?;
    *at = extra_at;
    u32::try_from(ifd_at).map_err(|_| GeoTiffError::TooLarge)
}
