//! The report's gridded surface: the same estimator as `seafuse grid`,
//! fed the report's accepted soundings, its IHO S-44 figures for
//! `report.json`, and three pictures: depth with hillshade, uncertainty,
//! and the strictest S-44 order each cell meets.

use crate::figures::{self, MapFigure, Raster};
use seafuse_core::grid::{SurfaceGrid, raster::order_code, s44};
use serde::Serialize;

/// Cell of the report's surface, m.
pub const REPORT_CELL_M: f64 = 0.25;
/// The pictures' longest side, cells; a larger site is sampled.
const MAX_PX: u64 = 560;

#[derive(Debug, Serialize)]
pub struct SurveyOrder {
    pub cell_m: f64,
    /// Cells with an estimate.
    pub cells: u64,
    /// Per S-44 order, the cells whose TVU (95 %) is within its limit at their depth.
    pub orders: Vec<s44::OrderFraction>,
}

pub fn survey_order(grid: &SurfaceGrid) -> SurveyOrder {
    let t = grid.orders();
    SurveyOrder { cell_m: grid.cell_m(), cells: t.cells, orders: t.fractions() }
}

/// Lambertian shade of a height field from the north-west, 45° up.
fn shade(dzdx: f64, dzdy: f64) -> f64 {
    let n = [-dzdx, -dzdy, 1.0];
    let l = [-0.5, 0.5, std::f64::consts::FRAC_1_SQRT_2];
    let len = (n[0] * n[0] + n[1] * n[1] + 1.0).sqrt();
    ((n[0] * l[0] + n[1] * l[1] + n[2] * l[2]) / len).clamp(0.0, 1.0)
}

const ORDER_COLOURS: [[u8; 3]; 5] =
    [[200, 40, 40], [26, 120, 60], [120, 190, 90], [240, 200, 80], [240, 140, 60]];

/// The three pictures (SVG), empty when the grid has no cell.
pub fn figures(grid: &SurfaceGrid, order: &SurveyOrder) -> Vec<String> {
    let Some(e) = grid.extent() else { return Vec::new() };
    let step = e.columns().max(e.rows()).div_ceil(MAX_PX).max(1);
    let (nx, ny) = (e.columns().div_ceil(step) as i64, e.rows().div_ceil(step) as i64);
    let step = step as i64;
    let cell = |x: i64, y: i64| grid.cell(e.i0 + x * step, e.j0 + y * step);
    let mut depths: Vec<f64> =
        (0..ny).flat_map(|y| (0..nx).filter_map(move |x| cell(x, y).map(|c| c.depth))).collect();
    depths.sort_by(f64::total_cmp);
    let lo = depths.get(depths.len() / 100).copied().unwrap_or(0.0);
    let hi =
        depths.get(depths.len().saturating_sub(1 + depths.len() / 100)).copied().unwrap_or(1.0);
    let hi = hi.max(lo + 0.1);
    let mut us: Vec<f64> = (0..ny)
        .flat_map(|y| (0..nx).filter_map(move |x| cell(x, y).map(|c| c.estimate.uncertainty)))
        .collect();
    us.sort_by(f64::total_cmp);
    let u_hi =
        us.get(us.len().saturating_sub(1 + us.len() / 100)).copied().unwrap_or(0.1).max(0.01);
    let (w, h) = (nx as usize, ny as usize);
    let (mut relief, mut sigma, mut orders) =
        (Raster::new(w, h, [255; 3]), Raster::new(w, h, [255; 3]), Raster::new(w, h, [255; 3]));
    let d = step as f64 * grid.cell_m();
    for y in 0..ny {
        for x in 0..nx {
            let Some(c) = cell(x, y) else { continue };
            let (px, py) = (x as usize, (ny - 1 - y) as usize);
            let z = |dx: i64, dy: i64| {
                cell(x + dx, y + dy).map_or(c.estimate.elevation, |n| n.estimate.elevation)
            };
            let s = shade((z(1, 0) - z(-1, 0)) / (2.0 * d), (z(0, 1) - z(0, -1)) / (2.0 * d));
            let base = figures::sequential(1.0 - (c.depth - lo) / (hi - lo));
            relief.set(px, py, base.map(|v| (f64::from(v) * (0.35 + 0.65 * s)) as u8));
            sigma.set(px, py, figures::sequential((c.estimate.uncertainty / u_hi).min(1.0)));
            let k = usize::from(order_code(c.order));
            orders.set(px, py, ORDER_COLOURS.get(k).copied().unwrap_or([0; 3]));
        }
    }
    let [x0, y0] = grid.corner(e.i0, e.j0);
    let [x1, y1] = grid.corner(e.i0 + nx * step, e.j0 + ny * step);
    let extent = [x0, y0, x1, y1];
    let x_label = format!("easting − {x0:.0} m");
    let y_label = format!("northing − {y0:.0} m");
    let fig = |title: &str, raster: &Raster, bar, legend| {
        MapFigure {
            title,
            raster,
            extent,
            axis_label: (&x_label, &y_label),
            bar,
            legend,
            markers: Vec::new(),
            boxes: Vec::new(),
        }
        .svg()
    };
    let pct = |i: usize| order.orders.get(i).map_or(0.0, |o| 100.0 * o.fraction);
    let legend = vec![
        (ORDER_COLOURS[1], format!("Exclusive ({:.1} %)", pct(0))),
        (ORDER_COLOURS[2], format!("Special ({:.1} %)", pct(1))),
        (ORDER_COLOURS[3], format!("1a / 1b ({:.1} %)", pct(2))),
        (ORDER_COLOURS[4], format!("2 ({:.1} %)", pct(4))),
        (ORDER_COLOURS[0], "none".to_string()),
    ];
    let title_d = format!("Gridded surface ({} m cells): depth with hillshade", grid.cell_m());
    let title_o = format!("IHO S-44 order met per cell (TVU at 95 %, {} cells)", order.cells);
    vec![
        fig(
            &title_d,
            &relief,
            Some((|t| figures::sequential(1.0 - t), lo, hi, "depth, m")),
            Vec::new(),
        ),
        fig(
            "Gridded surface: uncertainty (1 σ)",
            &sigma,
            Some((figures::sequential, 0.0, u_hi, "uncertainty, m")),
            Vec::new(),
        ),
        fig(&title_o, &orders, None, legend),
    ]
}
