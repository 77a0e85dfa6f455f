//! The surface as a GeoTIFF's bands (see [`crate::geotiff`]): the extent of
//! the cells with soundings, north up, one pixel per cell.

use super::{SurfaceGrid, s44};
use crate::geotiff::{self, GeoTiffError, NODATA, Raster};
use std::io::{Seek, Write};

/// The bands, in file order; the last only when a model was given.
pub const BANDS: [(&str, &str); 6] = [
    ("elevation (depth estimate, positive up)", "m"),
    ("uncertainty (1 sigma)", "m"),
    ("soundings", "count"),
    ("S-44 TVU (95 %)", "m"),
    ("S-44 order met (1 Exclusive, 2 Special, 3 1a/1b, 4 order 2, 0 none)", "order"),
    ("difference to the photogrammetry model (positive above)", "m"),
];

/// Code of an order in the order band: 1 Exclusive, 2 Special, 3 1a and
/// 1b (their TVU is the same), 4 order 2, 0 none met.
pub fn order_code(order: Option<usize>) -> u8 {
    match order {
        None => 0,
        Some(0) => 1,
        Some(1) => 2,
        Some(2 | 3) => 3,
        Some(_) => 4,
    }
}

/// The raster description of `grid` on zone `epsg`; none when it has no cell.
pub fn raster_of(grid: &SurfaceGrid, epsg: u32) -> Option<Raster> {
    let e = grid.extent()?;
    let bands = if grid.has_model() { BANDS.len() } else { BANDS.len() - 1 };
    let [left, _] = grid.corner(e.i0, e.j0);
    let [_, top] = grid.corner(e.i0, e.j1 + 1);
    Some(Raster {
        width: u32::try_from(e.columns()).ok()?,
        height: u32::try_from(e.rows()).ok()?,
        top_left: [left, top],
        pixel_m: grid.cell_m(),
        epsg,
        bands: BANDS.iter().take(bands).map(|(n, u)| (n.to_string(), u.to_string())).collect(),
    })
}

/// Writes `grid` as a GeoTIFF on zone `epsg`.
pub fn write_geotiff<W: Write + Seek>(
    out: &mut W,
    grid: &SurfaceGrid,
    epsg: u32,
) -> Result<(), GeoTiffError> {
    let Some(e) = grid.extent() else { return Err(GeoTiffError::Empty(0, 0)) };
    // An extent exists, so no raster means one side does not fit a u32.
    let raster = raster_of(grid, epsg).ok_or(GeoTiffError::TooLarge)?;
    let (width, height) = (raster.width, raster.height);
    geotiff::write(out, &raster, |x0, y0, bands| {
        let t = geotiff::TILE;
        for dy in 0..t.min(height.saturating_sub(y0)) {
            // Row 0 is the northern edge.
            let j = e.j1 - i64::from(y0 + dy);
            for dx in 0..t.min(width.saturating_sub(x0)) {
                let i = e.i0 + i64::from(x0 + dx);
                let Some(c) = grid.cell(i, j) else { continue };
                let k = (dy * t + dx) as usize;
                let values = [
                    c.estimate.elevation as f32,
                    c.estimate.uncertainty as f32,
                    c.estimate.count as f32,
                    c.tvu as f32,
                    f32::from(order_code(c.order)),
                    c.model_difference.map_or(NODATA, |d| d as f32),
                ];
                for (b, v) in bands.iter_mut().zip(values) {
                    if let Some(slot) = b.get_mut(k) {
                        *slot = v;
                    }
                }
            }
        }
    })
}

/// The S-44 figures of `grid`, for reports: per order, the cells meeting it.
pub fn order_fractions(grid: &SurfaceGrid) -> (u64, Vec<s44::OrderFraction>) {
    let t = grid.orders();
    (t.cells, t.fractions())
}
