//! Pictures for `seafuse report`, with no image library: rasters as PNG
//! (8-bit RGB, deflated by `flate2`), embedded as data
//! URIs inside inline SVG that draws axes, labels and colour bars.

use std::fmt::Write as _;

/// An RGB raster, row 0 at the top.
pub struct Raster {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Raster {
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Raster { width, height, rgb: fill.repeat(width * height) }
    }

    pub fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.width && y < self.height {
            let k = 3 * (y * self.width + x);
            if let Some(px) = self.rgb.get_mut(k..k + 3) {
                px.copy_from_slice(&c);
            }
        }
    }

    pub fn png(&self) -> Vec<u8> {
        png_rgb(self.width, self.height, &self.rgb)
    }
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(out.get(start..).unwrap_or(&[]));
    out.extend_from_slice(&crc.to_be_bytes());
}

/// PNG, colour type 2 (RGB), filter 0 on every row, deflate-compressed.
pub fn png_rgb(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let mut raw = Vec::with_capacity(height * (1 + 3 * width));
    for row in rgb.chunks(3 * width.max(1)).take(height) {
        raw.push(0);
        raw.extend_from_slice(row);
    }
    // Plan views are large flat areas of one colour: deflate makes them a
    // small part of the report.
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    let z = match std::io::Write::write_all(&mut enc, &raw) {
        Ok(()) => enc.finish().unwrap_or_default(),
        Err(_) => Vec::new(),
    };
    let mut out = vec![0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1A, b'\n'];
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&(width as u32).to_be_bytes());
    ihdr.extend_from_slice(&(height as u32).to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [
            c.first().copied().unwrap_or(0),
            c.get(1).copied().unwrap_or(0),
            c.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Viridis-like ramp, t in 0..1 (8 control points, linear between).
pub fn sequential(t: f64) -> [u8; 3] {
    const C: [[f64; 3]; 8] = [
        [68.0, 1.0, 84.0],
        [70.0, 50.0, 127.0],
        [54.0, 92.0, 141.0],
        [39.0, 127.0, 142.0],
        [31.0, 161.0, 135.0],
        [74.0, 194.0, 109.0],
        [159.0, 218.0, 58.0],
        [253.0, 231.0, 37.0],
    ];
    ramp(&C, t)
}

/// Blue–white–red, t in 0..1 (0.5 = white): signed distances.
pub fn diverging(t: f64) -> [u8; 3] {
    const C: [[f64; 3]; 5] = [
        [33.0, 102.0, 172.0],
        [146.0, 197.0, 222.0],
        [247.0, 247.0, 247.0],
        [244.0, 165.0, 130.0],
        [178.0, 24.0, 43.0],
    ];
    ramp(&C, t)
}

fn ramp<const N: usize>(c: &[[f64; 3]; N], t: f64) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (N - 1) as f64;
    let i = (x.floor() as usize).min(N - 2);
    let f = x - i as f64;
    let (a, b) = (c[i], c[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

fn css(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// A colour bar: ramp, value at its bottom, value at its top, label.
pub type ColourBar<'a> = (fn(f64) -> [u8; 3], f64, f64, &'a str);

/// A map: the raster over `extent` = [x0, y0, x1, y1] (metres, labelled
/// relative to x0, y0), a colour bar from `bar` (`None` for a categorical
/// legend given in `legend`), and optional point markers with labels.
pub struct MapFigure<'a> {
    pub title: &'a str,
    pub raster: &'a Raster,
    pub extent: [f64; 4],
    pub axis_label: (&'a str, &'a str),
    pub bar: Option<ColourBar<'a>>,
    pub legend: Vec<([u8; 3], String)>,
    pub markers: Vec<([f64; 2], String)>,
    pub boxes: Vec<[f64; 4]>,
}

const MAP_PX: f64 = 560.0;

impl MapFigure<'_> {
    pub fn svg(&self) -> String {
        let [x0, y0, x1, y1] = self.extent;
        let (w, h) = ((x1 - x0).max(1e-9), (y1 - y0).max(1e-9));
        let scale = MAP_PX / w.max(h);
        let (pw, ph) = (w * scale, h * scale);
        let (ml, mt) = (70.0, 36.0);
        let total_w = ml + pw + 150.0;
        let total_h = mt + ph + 60.0;
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total_w:.0}" height="{total_h:.0}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(
            s,
            r#"<text x="{ml}" y="20" font-size="15" font-weight="bold">{}</text>"#,
            esc(self.title)
        );
        let _ = write!(
            s,
            r#"<image x="{ml}" y="{mt}" width="{pw:.1}" height="{ph:.1}" preserveAspectRatio="none" style="image-rendering:pixelated" href="data:image/png;base64,{}"/>"#,
            base64(&self.raster.png())
        );
        let _ = write!(
            s,
            r##"<rect x="{ml}" y="{mt}" width="{pw:.1}" height="{ph:.1}" fill="none" stroke="#333"/>"##
        );
        let step = nice_step(w.max(h) / 6.0);
        let px = |x: f64| ml + (x - x0) * scale;
        let py = |y: f64| mt + ph - (y - y0) * scale;
        let mut t = 0.0;
        while t <= w + 1e-9 {
            let x = px(x0 + t);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#333"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{t:.0}</text>"##,
                mt + ph,
                mt + ph + 5.0,
                mt + ph + 18.0
            );
            t += step;
        }
        let mut t = 0.0;
        while t <= h + 1e-9 {
            let y = py(y0 + t);
            let _ = write!(
                s,
                r##"<line x1="{:.1}" y1="{y:.1}" x2="{ml}" y2="{y:.1}" stroke="#333"/><text x="{:.1}" y="{:.1}" text-anchor="end">{t:.0}</text>"##,
                ml - 5.0,
                ml - 8.0,
                y + 4.0
            );
            t += step;
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ml + pw / 2.0,
            mt + ph + 36.0,
            esc(self.axis_label.0)
        );
        let _ = write!(
            s,
            r#"<text x="16" y="{:.1}" text-anchor="middle" transform="rotate(-90 16 {:.1})">{}</text>"#,
            mt + ph / 2.0,
            mt + ph / 2.0,
            esc(self.axis_label.1)
        );
        for b in &self.boxes {
            let (bx, by) = (px(b[0]), py(b[3]));
            let _ = write!(
                s,
                r##"<rect x="{bx:.1}" y="{by:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#000" stroke-width="2" stroke-dasharray="6 3"/>"##,
                (b[2] - b[0]) * scale,
                (b[3] - b[1]) * scale
            );
        }
        for (p, label) in &self.markers {
            let (x, y) = (px(p[0]), py(p[1]));
            let _ = write!(
                s,
                r##"<circle cx="{x:.1}" cy="{y:.1}" r="6" fill="none" stroke="#000" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-weight="bold">{}</text>"##,
                x + 9.0,
                y - 6.0,
                esc(label)
            );
        }
        let bx = ml + pw + 24.0;
        if let Some((map, lo, hi, label)) = self.bar {
            let n = 40;
            let bh = ph.min(300.0);
            for k in 0..n {
                let t = 1.0 - (k as f64 + 0.5) / n as f64;
                let _ = write!(
                    s,
                    r#"<rect x="{bx:.1}" y="{:.1}" width="18" height="{:.2}" fill="{}"/>"#,
                    mt + k as f64 * bh / n as f64,
                    bh / n as f64 + 0.5,
                    css(map(t))
                );
            }
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}">{}</text><text x="{:.1}" y="{:.1}">{}</text><text x="{:.1}" y="{:.1}">{}</text>"#,
                bx + 24.0,
                mt + 10.0,
                fmt_num(hi),
                bx + 24.0,
                mt + bh,
                fmt_num(lo),
                bx,
                mt + bh + 22.0,
                esc(label)
            );
        }
        for (k, (c, label)) in self.legend.iter().enumerate() {
            let y = mt + k as f64 * 22.0;
            let _ = write!(
                s,
                r##"<rect x="{bx:.1}" y="{y:.1}" width="16" height="16" fill="{}" stroke="#333"/><text x="{:.1}" y="{:.1}">{}</text>"##,
                css(*c),
                bx + 22.0,
                y + 13.0,
                esc(label)
            );
        }
        s.push_str("</svg>");
        s
    }
}

fn fmt_num(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    let f = raw / p;
    // Geometric midpoints between 1, 2, 5 and 10: a step is never more
    // than a factor sqrt(2.5) away from the one asked for.
    (if f < std::f64::consts::SQRT_2 {
        1.0
    } else if f < 10f64.sqrt() {
        2.0
    } else if f < 50f64.sqrt() {
        5.0
    } else {
        10.0
    }) * p
}

pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A chart of one or more series (x, y) with axes; `None` y gaps a series.
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: Vec<(String, [u8; 3], Vec<[f64; 2]>)>,
    /// Bars instead of lines: (left edge, width, height) per bar.
    pub bars: Vec<[f64; 3]>,
    pub vlines: Vec<(f64, String)>,
}

impl Chart<'_> {
    pub fn svg(&self) -> String {
        let (w, h, ml, mt, mb) = (760.0, 280.0, 70.0, 36.0, 46.0);
        let pts = self.series.iter().flat_map(|s| s.2.iter().copied());
        let bar_pts = self.bars.iter().flat_map(|b| [[b[0], 0.0], [b[0] + b[1], b[2]]]);
        let all: Vec<[f64; 2]> =
            pts.chain(bar_pts).filter(|p| p[0].is_finite() && p[1].is_finite()).collect();
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" font-family="sans-serif" font-size="12">"#,
            w + ml + 150.0,
            h + mt + mb
        );
        let _ = write!(
            s,
            r#"<text x="{ml}" y="20" font-size="15" font-weight="bold">{}</text>"#,
            esc(self.title)
        );
        if all.is_empty() {
            let _ =
                write!(s, r#"<text x="{ml}" y="{:.0}">nothing to plot</text></svg>"#, mt + 40.0);
            return s;
        }
        let (mut x0, mut x1, mut y0, mut y1) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for p in &all {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        if self.bars.is_empty() {
            let pad = 0.1 * (y1 - y0).max(1e-3);
            y0 -= pad;
            y1 += pad;
        } else {
            y0 = 0.0;
        }
        if x1 - x0 < 1e-9 {
            x1 = x0 + 1.0;
        }
        if y1 - y0 < 1e-9 {
            y1 = y0 + 1.0;
        }
        let px = |x: f64| ml + (x - x0) / (x1 - x0) * w;
        let py = |y: f64| mt + h - (y - y0) / (y1 - y0) * h;
        let _ = write!(
            s,
            r##"<rect x="{ml}" y="{mt}" width="{w}" height="{h}" fill="#fafafa" stroke="#333"/>"##
        );
        let xs = nice_step((x1 - x0) / 8.0);
        let mut t = (x0 / xs).ceil() * xs;
        while t <= x1 + 1e-9 {
            let x = px(t);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#ccc"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                mt,
                mt + h,
                mt + h + 16.0,
                fmt_num(t)
            );
            t += xs;
        }
        let ys = nice_step((y1 - y0) / 5.0);
        let mut t = (y0 / ys).ceil() * ys;
        while t <= y1 + 1e-9 {
            let y = py(t);
            let _ = write!(
                s,
                r##"<line x1="{ml}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ccc"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                ml + w,
                ml - 6.0,
                y + 4.0,
                fmt_num(t)
            );
            t += ys;
        }
        for b in &self.bars {
            let _ = write!(
                s,
                r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="#4a78b5"/>"##,
                px(b[0]),
                py(b[2]),
                (px(b[0] + b[1]) - px(b[0])).max(0.5),
                (py(0.0) - py(b[2])).max(0.0)
            );
        }
        for (x, label) in &self.vlines {
            let _ = write!(
                s,
                r##"<line x1="{:.1}" y1="{mt}" x2="{:.1}" y2="{:.1}" stroke="#b2182b" stroke-dasharray="4 3"/><text x="{:.1}" y="{:.1}" fill="#b2182b">{}</text>"##,
                px(*x),
                px(*x),
                mt + h,
                px(*x) + 4.0,
                mt + 14.0,
                esc(label)
            );
        }
        for (k, (name, c, pts)) in self.series.iter().enumerate() {
            let mut d = String::new();
            let mut pen = false;
            for p in pts {
                if p[0].is_finite() && p[1].is_finite() {
                    let _ = write!(
                        d,
                        "{}{:.1},{:.1} ",
                        if pen { "L" } else { "M" },
                        px(p[0]),
                        py(p[1])
                    );
                    pen = true;
                } else {
                    pen = false;
                }
            }
            let _ =
                write!(s, r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.8"/>"#, css(*c));
            if pts.len() < 60 {
                for p in pts.iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
                    let _ = write!(
                        s,
                        r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{}"/>"#,
                        px(p[0]),
                        py(p[1]),
                        css(*c)
                    );
                }
            }
            let y = mt + 10.0 + k as f64 * 20.0;
            let _ = write!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="14" height="4" fill="{}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                ml + w + 12.0,
                y - 4.0,
                css(*c),
                ml + w + 32.0,
                y + 2.0,
                esc(name)
            );
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ml + w / 2.0,
            mt + h + 36.0,
            esc(self.x_label)
        );
        let _ = write!(
            s,
            r#"<text x="16" y="{:.1}" text-anchor="middle" transform="rotate(-90 16 {:.1})">{}</text>"#,
            mt + h / 2.0,
            mt + h / 2.0,
            esc(self.y_label)
        );
        s.push_str("</svg>");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksums_and_base64_match_their_standards() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(base64(b"Man"), "TWFu");
        assert_eq!(base64(b"Ma"), "TWE=");
        assert_eq!(base64(b"M"), "TQ==");
    }

    #[test]
    fn png_has_signature_header_and_end() {
        let r = Raster::new(3, 2, [1, 2, 3]);
        let png = r.png();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&png[12..16], b"IHDR");
        assert_eq!(&png[png.len() - 8..png.len() - 4], b"IEND");
    }

    #[test]
    fn ramps_span_their_ends() {
        assert_eq!(sequential(0.0), [68, 1, 84]);
        assert_eq!(sequential(1.0), [253, 231, 37]);
        assert_eq!(diverging(0.5), [247, 247, 247]);
        assert_eq!(nice_step(3.3), 5.0);
    }
}
