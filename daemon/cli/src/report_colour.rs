//! The report's look at soundings coloured from photographs (`seafuse
//! report --coloured FILE`, FILE from `seafuse colour`): how many took a
//! colour, and two pictures of them as a point-cloud viewer shows them,
//! from above and obliquely, with the soundings no photograph saw in grey.

use anyhow::Context;
use seafuse_core::cloud::{self, PointCloud};
use seafuse_core::colour::{Camera, Distortion, Intrinsics, Pose, render_points};
use serde::Serialize;
use std::path::Path;

/// What the coloured file holds.
#[derive(Debug, Clone, Serialize)]
pub struct ColourNumbers {
    pub file: String,
    pub soundings: usize,
    /// Soundings with at least one view (`views` > 0).
    pub coloured: usize,
    pub coloured_fraction: f64,
    /// The mean number of photographs blended into a coloured sounding.
    pub mean_views: f64,
}

/// A sounding no photograph saw.
const UNSEEN: [u8; 3] = [150, 150, 150];
const WIDTH: u32 = 900;
const HEIGHT: u32 = 600;

/// Reads `path` and returns its numbers and the report's HTML for it.
pub fn section(path: &Path) -> anyhow::Result<(ColourNumbers, String)> {
    let cloud = cloud::read_cloud(path)
        .with_context(|| format!("cannot read the coloured soundings {}", path.display()))?;
    let views = cloud.attribute("views").with_context(|| {
        format!("{} has no `views` attribute: is it the output of seafuse colour?", path.display())
    })?;
    let colours =
        cloud.colours.as_ref().with_context(|| format!("{} has no colours", path.display()))?;
    let shown: Vec<[u8; 3]> = colours
        .iter()
        .zip(&views.values)
        .map(|(c, v)| if *v > 0.0 { *c } else { UNSEEN })
        .collect();
    let coloured = views.values.iter().filter(|v| **v > 0.0).count();
    let total_views: f64 = views.values.iter().filter(|v| **v > 0.0).sum();
    let numbers = ColourNumbers {
        file: path.display().to_string(),
        soundings: cloud.len(),
        coloured,
        coloured_fraction: if cloud.is_empty() {
            0.0
        } else {
            coloured as f64 / cloud.len() as f64
        },
        mean_views: if coloured == 0 { 0.0 } else { total_views / coloured as f64 },
    };
    let mut html = format!(
        "<div><h2>Colour from the photographs</h2><p><code>{}</code>: {} of {} soundings coloured ({:.1} %), {:.2} photographs each on average; grey: seen by none. The views frame the coloured soundings.</p>",
        crate::figures::esc(&numbers.file),
        numbers.coloured,
        numbers.soundings,
        100.0 * numbers.coloured_fraction,
        numbers.mean_views
    );
    let points = centred(&cloud);
    let frame = frame(&points, &views.values);
    let spacing = spacing_of(&points, frame);
    for (title, view) in views_of(frame) {
        let image = render_points(&view, &points, &shown, spacing, false)
            .context("the view has no pixels")?;
        let png = crate::figures::png_rgb(WIDTH as usize, HEIGHT as usize, &image.pixels);
        html.push_str(&format!(
            "<figure style=\"display:inline-block;margin:4px\"><img alt=\"{title}\" src=\"data:image/png;base64,{}\"><figcaption>{title}</figcaption></figure>",
            crate::figures::base64(&png)
        ));
    }
    html.push_str("</div>");
    Ok((numbers, html))
}

/// The soundings about their centre, so the views work in metres near zero.
fn centred(cloud: &PointCloud) -> Vec<[f64; 3]> {
    let c = cloud.centre();
    cloud.positions.iter().map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]]).collect()
}

/// The plan extent the views show: the coloured soundings' with a quarter
/// of its size around it (photographs cover the wreck, a small part of a
/// survey), or every sounding's when none is coloured.
fn frame(points: &[[f64; 3]], views: &[f64]) -> [f64; 4] {
    let extent = |keep: &dyn Fn(usize) -> bool| {
        points.iter().enumerate().filter(|(i, _)| keep(*i)).fold(
            [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
            |e, (_, p)| [e[0].min(p[0]), e[1].min(p[1]), e[2].max(p[0]), e[3].max(p[1])],
        )
    };
    let coloured = extent(&|i| views.get(i).is_some_and(|v| *v > 0.0));
    if !coloured[0].is_finite() {
        let all = extent(&|_| true);
        return if all[0].is_finite() { all } else { [0.0; 4] };
    }
    let [x0, y0, x1, y1] = coloured;
    let (mx, my) = (0.25 * (x1 - x0), 0.25 * (y1 - y0));
    [x0 - mx, y0 - my, x1 + mx, y1 + my]
}

/// The soundings' mean spacing within the frame: each is drawn that wide.
fn spacing_of(points: &[[f64; 3]], [x0, y0, x1, y1]: [f64; 4]) -> f64 {
    let inside =
        points.iter().filter(|p| p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1).count();
    ((x1 - x0) * (y1 - y0) / inside.max(1) as f64).sqrt().clamp(0.005, 1.0)
}

/// From above, north up; and from the south-west, 35° down: each far
/// enough back that the frame fits the picture.
fn views_of([x0, y0, x1, y1]: [f64; 4]) -> [(&'static str, Camera); 2] {
    let half = (0.5 * (x1 - x0).max(y1 - y0)).max(0.5);
    let f = 0.5 * f64::from(HEIGHT) / 25f64.to_radians().tan();
    let lens = Intrinsics {
        width: WIDTH,
        height: HEIGHT,
        fx: f,
        fy: f,
        skew: 0.0,
        cx: 0.5 * f64::from(WIDTH),
        cy: 0.5 * f64::from(HEIGHT),
        distortion: Distortion::default(),
    };
    let back = 1.15 * half / 25f64.to_radians().tan();
    let centre = [0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0];
    let (d, e) = (35f64.to_radians(), 45f64.to_radians());
    let oblique = [
        centre[0] - back * d.cos() * e.cos(),
        centre[1] - back * d.cos() * e.sin(),
        back * d.sin(),
    ];
    let camera = |label: &str, pose| Camera { label: label.into(), intrinsics: lens, pose };
    let above = [centre[0], centre[1], back];
    [
        ("from above, north up", camera("above", Pose::looking_at(above, centre))),
        ("from the south-west, 35° down", camera("oblique", Pose::looking_at(oblique, centre))),
    ]
}
