//! The site: a sloping, rippled seabed and a wreck on it, in the mission
//! frame, built for fast ray casting.
//!
//! # Mission frame
//! Local east-north-up, metres: `x` east, `y` north, `z` up, origin at the
//! scenario's mission origin on the sea surface (`z = -depth`). Mission `x`,
//! `y` plus the origin's UTM easting / northing give UTM coordinates.
//!
//! The seabed is an analytic height field, intersected by conservative
//! sphere tracing from a bounding plane plus Newton refinement (a handful of
//! evaluations per ray). The procedural wreck is a few analytic primitives
//! (cylinders, boxes, a sphere) behind one bounding box; a wreck from a point
//! cloud is a height grid marched cell by cell inside its bounding box.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::scenario::{SeabedConfig, WreckConfig, WreckKind};

pub type Vec3 = Vector3<f64>;

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Surface {
    Seabed,
    /// A part of the wreck (index into [`Wreck::part_names`]).
    Wreck(u8),
}

impl Surface {
    /// 0 for the seabed, 1 + part for the wreck (as written in truth files).
    pub fn code(self) -> u8 {
        match self {
            Surface::Seabed => 0,
            Surface::Wreck(p) => p.saturating_add(1),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, metres.
    pub t: f64,
    pub point: Vec3,
    /// Unit surface normal, facing the ray's origin.
    pub normal: Vec3,
    pub surface: Surface,
}

/// A sloping plane with sinuous sand ripples.
#[derive(Debug, Clone)]
pub struct Seabed {
    centre: [f64; 2],
    z0: f64,
    grad: [f64; 2],
    amp: f64,
    wave: [f64; 2],
    crest: [f64; 2],
    /// Upper bound of |grad h|.
    lipschitz: f64,
}

const SINUOSITY: f64 = 0.6;
const SINUOSITY_K: f64 = 0.35;

impl Seabed {
    pub fn new(cfg: &SeabedConfig, centre: [f64; 2]) -> Self {
        let down = cfg.downslope_heading_deg.to_radians();
        let s = cfg.slope_deg.to_radians().tan();
        let grad = [-s * down.sin(), -s * down.cos()];
        let hc = cfg.ripple_crest_heading_deg.to_radians();
        let crest = [hc.sin(), hc.cos()];
        let k = std::f64::consts::TAU / cfg.ripple_wavelength_m;
        let wave = [crest[1] * k, -crest[0] * k];
        let amp = cfg.ripple_amplitude_m;
        let lipschitz = s + amp * (k + SINUOSITY * SINUOSITY_K);
        Self { centre, z0: -cfg.depth_m, grad, amp, wave, crest, lipschitz }
    }

    fn phase(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.centre[0], y - self.centre[1]);
        let along = self.crest[0] * dx + self.crest[1] * dy;
        let ph = self.wave[0] * dx + self.wave[1] * dy + SINUOSITY * (SINUOSITY_K * along).sin();
        (ph, along)
    }

    /// Seabed height (z up) at a horizontal position.
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - self.centre[0], y - self.centre[1]);
        let (ph, _) = self.phase(x, y);
        self.z0 + self.grad[0] * dx + self.grad[1] * dy + self.amp * ph.sin()
    }

    /// Height without the ripples: what a depth controller smooths to.
    pub fn mean_height(&self, x: f64, y: f64) -> f64 {
        self.z0 + self.grad[0] * (x - self.centre[0]) + self.grad[1] * (y - self.centre[1])
    }

    fn gradient(&self, x: f64, y: f64) -> [f64; 2] {
        let (ph, along) = self.phase(x, y);
        let c = self.amp * ph.cos();
        let m = SINUOSITY * SINUOSITY_K * (SINUOSITY_K * along).cos();
        [
            self.grad[0] + c * (self.wave[0] + m * self.crest[0]),
            self.grad[1] + c * (self.wave[1] + m * self.crest[1]),
        ]
    }

    pub fn normal(&self, x: f64, y: f64) -> Vec3 {
        let g = self.gradient(x, y);
        Vec3::new(-g[0], -g[1], 1.0).normalize()
    }

    /// First crossing of the ray `o + t d` (d unit) with the seabed in `(t_min, t_max]`.
    pub fn cast(&self, o: &Vec3, d: &Vec3, t_min: f64, t_max: f64) -> Option<f64> {
        let f = |t: f64| {
            let p = o + d * t;
            p.z - self.height(p.x, p.y)
        };
        // Start where the ray meets the plane `amp` above the mean seabed:
        // the surface lies wholly below it, so nothing earlier can be hit.
        let g = self.grad;
        let plane = |p: &Vec3| {
            p.z - (self.z0
                + g[0] * (p.x - self.centre[0])
                + g[1] * (p.y - self.centre[1])
                + self.amp)
        };
        let above = plane(o);
        let rate = d.z - g[0] * d.x - g[1] * d.y;
        let mut t = t_min;
        if above > 0.0 {
            if rate >= 0.0 {
                return None;
            }
            t = t.max(above / -rate);
        }
        if t > t_max {
            return None;
        }
        let denom = d.z.abs() + self.lipschitz * (d.x * d.x + d.y * d.y).sqrt();
        let mut ft = f(t);
        if ft <= 0.0 {
            // Origin under the seabed: nothing to see.
            return if t == t_min { None } else { Some(t) };
        }
        for _ in 0..200 {
            if ft < 2e-3 {
                break;
            }
            t += ft / denom;
            if t > t_max {
                return None;
            }
            ft = f(t);
        }
        // Newton from just above the surface converges on the first crossing.
        for _ in 0..4 {
            let p = o + d * t;
            let gr = self.gradient(p.x, p.y);
            let slope = d.z - gr[0] * d.x - gr[1] * d.y;
            if slope >= -1e-9 {
                break;
            }
            let step = -ft / slope;
            t += step;
            ft = f(t);
            if step.abs() < 1e-10 {
                break;
            }
        }
        (t > t_min && t <= t_max).then_some(t)
    }
}

/// Shape of one wreck primitive, in its own frame.
#[derive(Debug, Clone, Copy)]
enum Shape {
    /// Capped cylinder along local x: |x| <= half_len, y² + z² <= r².
    Cylinder {
        r: f64,
        half_len: f64,
    },
    /// Box with the given half extents.
    Cuboid {
        half: [f64; 3],
    },
    Sphere {
        r: f64,
    },
}

#[derive(Debug, Clone)]
struct Part {
    shape: Shape,
    /// Local to mission frame.
    rot: Matrix3<f64>,
    centre: Vec3,
    lo: Vec3,
    hi: Vec3,
    id: u8,
}

impl Part {
    fn new(shape: Shape, rot: Matrix3<f64>, centre: Vec3, id: u8) -> Self {
        let e = match shape {
            Shape::Cylinder { r, half_len } => [half_len, r, r],
            Shape::Cuboid { half } => half,
            Shape::Sphere { r } => [r, r, r],
        };
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    let p = centre + rot * Vec3::new(sx * e[0], sy * e[1], sz * e[2]);
                    lo = lo.inf(&p);
                    hi = hi.sup(&p);
                }
            }
        }
        Self { shape, rot, centre, lo, hi, id }
    }

    /// Nearest entry of the ray into the part after `t_min`, with the local normal.
    fn cast(&self, o: &Vec3, d: &Vec3, t_min: f64, t_max: f64) -> Option<(f64, Vec3)> {
        slab(o, d, &self.lo, &self.hi, t_min, t_max)?;
        let rt = self.rot.transpose();
        let lo = rt * (o - self.centre);
        let ld = rt * d;
        let (t, n) = match self.shape {
            Shape::Sphere { r } => {
                let b = lo.dot(&ld);
                let c = lo.norm_squared() - r * r;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                if t <= t_min || t > t_max {
                    return None;
                }
                (t, (lo + ld * t) / r)
            }
            Shape::Cuboid { half } => {
                let mut t0 = t_min;
                let mut t1 = t_max;
                let mut axis = 0;
                let mut sign = 0.0;
                for i in 0..3 {
                    if ld[i].abs() < 1e-15 {
                        if lo[i].abs() > half[i] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[i];
                    let mut a = (-half[i] - lo[i]) * inv;
                    let mut b = (half[i] - lo[i]) * inv;
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                    }
                    if a > t0 {
                        t0 = a;
                        axis = i;
                        sign = -ld[i].signum();
                    }
                    t1 = t1.min(b);
                    if t0 > t1 {
                        return None;
                    }
                }
                if sign == 0.0 {
                    return None;
                }
                let mut n = Vec3::zeros();
                n[axis] = sign;
                (t0, n)
            }
            Shape::Cylinder { r, half_len } => {
                let mut best: Option<(f64, Vec3)> = None;
                let a = ld.y * ld.y + ld.z * ld.z;
                if a > 1e-15 {
                    let b = lo.y * ld.y + lo.z * ld.z;
                    let c = lo.y * lo.y + lo.z * lo.z - r * r;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let x = lo.x + ld.x * t;
                        if t > t_min && t <= t_max && x.abs() <= half_len {
                            let p = lo + ld * t;
                            best = Some((t, Vec3::new(0.0, p.y / r, p.z / r)));
                        }
                    }
                }
                if ld.x.abs() > 1e-15 {
                    for cap in [-half_len, half_len] {
                        let t = (cap - lo.x) / ld.x;
                        if t > t_min && t <= t_max && best.is_none_or(|(bt, _)| t < bt) {
                            let p = lo + ld * t;
                            if p.y * p.y + p.z * p.z <= r * r {
                                best = Some((t, Vec3::new(cap.signum(), 0.0, 0.0)));
                            }
                        }
                    }
                }
                best?
            }
        };
        Some((t, self.rot * n))
    }

    /// Signed distance from a mission-frame point to the part's surface.
    fn distance(&self, p: &Vec3) -> f64 {
        let l = self.rot.transpose() * (p - self.centre);
        match self.shape {
            Shape::Sphere { r } => l.norm() - r,
            Shape::Cuboid { half } => box_sdf(&l, &Vec3::from(half)),
            Shape::Cylinder { r, half_len } => {
                let radial = (l.y * l.y + l.z * l.z).sqrt() - r;
                let axial = l.x.abs() - half_len;
                let out = (radial.max(0.0).powi(2) + axial.max(0.0).powi(2)).sqrt();
                out + radial.max(axial).min(0.0)
            }
        }
    }
}

fn box_sdf(l: &Vec3, half: &Vec3) -> f64 {
    let q = l.abs() - half;
    q.sup(&Vec3::zeros()).norm() + q.max().min(0.0)
}

/// Entry distance of a ray into an axis-aligned box, if it enters before `t_max`.
fn slab(o: &Vec3, d: &Vec3, lo: &Vec3, hi: &Vec3, t_min: f64, t_max: f64) -> Option<(f64, f64)> {
    let mut t0 = t_min;
    let mut t1 = t_max;
    for i in 0..3 {
        if d[i].abs() < 1e-15 {
            if o[i] < lo[i] || o[i] > hi[i] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[i];
        let mut a = (lo[i] - o[i]) * inv;
        let mut b = (hi[i] - o[i]) * inv;
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        t0 = t0.max(a);
        t1 = t1.min(b);
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

/// A height grid (z up, mission frame) standing on the seabed, from a point cloud.
#[derive(Debug, Clone)]
pub struct HeightGrid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    /// Top of the wreck per cell; NaN where the cloud has no point.
    z: Vec<f64>,
    lo: Vec3,
    hi: Vec3,
}

impl HeightGrid {
    /// Rasterises mission-frame points (the highest point per cell wins).
    pub fn from_points(points: &[Vec3], cell: f64) -> Option<Self> {
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for p in points {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if points.is_empty() || cell.is_nan() || cell <= 0.0 {
            return None;
        }
        let nx = ((hi.x - lo.x) / cell).floor() as usize + 1;
        let ny = ((hi.y - lo.y) / cell).floor() as usize + 1;
        if nx.checked_mul(ny)? > 50_000_000 {
            return None;
        }
        let mut z = vec![f64::NAN; nx * ny];
        for p in points {
            let i = ((p.x - lo.x) / cell) as usize;
            let j = ((p.y - lo.y) / cell) as usize;
            if let Some(c) = z.get_mut(j * nx + i)
                && (c.is_nan() || *c < p.z)
            {
                *c = p.z;
            }
        }
        Some(Self { x0: lo.x, y0: lo.y, cell, nx, ny, z, lo, hi })
    }

    fn top(&self, x: f64, y: f64) -> Option<f64> {
        let fi = (x - self.x0) / self.cell;
        let fj = (y - self.y0) / self.cell;
        if fi < 0.0 || fj < 0.0 {
            return None;
        }
        let (i, j) = (fi as usize, fj as usize);
        if i >= self.nx || j >= self.ny {
            return None;
        }
        self.z.get(j * self.nx + i).copied().filter(|z| !z.is_nan())
    }

    fn cast(&self, o: &Vec3, d: &Vec3, t_min: f64, t_max: f64) -> Option<(f64, Vec3)> {
        let (t0, t1) = slab(o, d, &self.lo, &self.hi, t_min, t_max)?;
        let step = self.cell * 0.5;
        let inside = |t: f64| {
            let p = o + d * t;
            self.top(p.x, p.y).is_some_and(|z| p.z <= z)
        };
        let mut t = t0;
        while t <= t1 {
            if inside(t) {
                let (mut a, mut b) = ((t - step).max(t0), t);
                for _ in 0..30 {
                    let m = 0.5 * (a + b);
                    if inside(m) { b = m } else { a = m }
                }
                let p = o + d * b;
                let dzdx = self.top(p.x + self.cell, p.y).zip(self.top(p.x - self.cell, p.y));
                let dzdy = self.top(p.x, p.y + self.cell).zip(self.top(p.x, p.y - self.cell));
                let gx = dzdx.map_or(0.0, |(a, b)| (a - b) / (2.0 * self.cell));
                let gy = dzdy.map_or(0.0, |(a, b)| (a - b) / (2.0 * self.cell));
                return Some((b, Vec3::new(-gx, -gy, 1.0).normalize()));
            }
            t += step;
        }
        None
    }
}

/// The wreck on the seabed.
#[derive(Debug, Clone)]
pub struct Wreck {
    parts: Vec<Part>,
    grid: Option<HeightGrid>,
    lo: Vec3,
    hi: Vec3,
    names: Vec<&'static str>,
}

impl Wreck {
    pub fn empty() -> Self {
        Self {
            parts: Vec::new(),
            grid: None,
            lo: Vec3::repeat(f64::INFINITY),
            hi: Vec3::repeat(f64::NEG_INFINITY),
            names: Vec::new(),
        }
    }

    /// The procedural aircraft (JU88-like at scale 1), standing on `seabed`.
    pub fn aircraft(cfg: &WreckConfig, seabed: &Seabed) -> Self {
        let s = cfg.scale;
        let centre_xy = [cfg.east_m, cfg.north_m];
        let ground = seabed.mean_height(centre_xy[0], centre_xy[1]);
        // Wreck frame: x to the nose, y to port, z up; the list rolls the
        // starboard (-y) wing down for positive roll.
        let yaw = std::f64::consts::FRAC_PI_2 - cfg.heading_deg.to_radians();
        let frame = (Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), cfg.roll_deg.to_radians()))
        .into_inner();
        let origin = Vec3::new(centre_xy[0], centre_xy[1], ground);
        let b = cfg.burial_m;
        let r = 0.85 * s;
        let mut w = Self::empty();
        let mut add = |name: &'static str, shape: Shape, local_rot: Matrix3<f64>, c: Vec3| {
            let id = w.names.len() as u8;
            w.names.push(name);
            w.parts.push(Part::new(shape, frame * local_rot, origin + frame * c, id));
        };
        let eye = Matrix3::identity();
        let fz = r - b;
        add("fuselage", Shape::Cylinder { r, half_len: 4.5 * s }, eye, Vec3::new(0.5 * s, 0.0, fz));
        add("nose", Shape::Sphere { r }, eye, Vec3::new(5.0 * s, 0.0, fz));
        let wz = 0.35 * s - 0.5 * b;
        add(
            "port wing",
            Shape::Cuboid { half: [1.3 * s, 4.4 * s, 0.17 * s] },
            eye,
            Vec3::new(0.8 * s, 5.2 * s, wz),
        );
        // The starboard outer wing broke off at the tip.
        add(
            "starboard wing",
            Shape::Cuboid { half: [1.3 * s, 3.6 * s, 0.17 * s] },
            eye,
            Vec3::new(0.8 * s, -4.4 * s, wz),
        );
        for (name, y) in [("port engine", 2.9), ("starboard engine", -2.9)] {
            add(
                name,
                Shape::Cylinder { r: 0.6 * s, half_len: 2.0 * s },
                eye,
                Vec3::new(2.0 * s, y * s, wz + 0.45 * s),
            );
        }
        // The tail broke off behind the wing and lies skewed beside the fuselage.
        let skew = Rotation3::from_axis_angle(&Vector3::z_axis(), 25f64.to_radians()).into_inner();
        let tail_c = Vec3::new(-6.9 * s, 1.1 * s, 0.55 * s - 0.6 * b);
        add("tail", Shape::Cylinder { r: 0.55 * s, half_len: 2.7 * s }, skew, tail_c);
        add(
            "tailplane",
            Shape::Cuboid { half: [0.6 * s, 2.6 * s, 0.08 * s] },
            skew,
            tail_c + skew * Vec3::new(-2.2 * s, 0.0, 0.15 * s),
        );
        let lean =
            skew * Rotation3::from_axis_angle(&Vector3::x_axis(), 55f64.to_radians()).into_inner();
        add(
            "fin",
            Shape::Cuboid { half: [0.8 * s, 0.07 * s, 0.9 * s] },
            lean,
            tail_c + skew * Vec3::new(-2.3 * s, 0.5 * s, 0.75 * s),
        );
        for p in &w.parts {
            w.lo = w.lo.inf(&p.lo);
            w.hi = w.hi.sup(&p.hi);
        }
        w
    }

    /// A wreck from a cloud already in the mission frame.
    pub fn from_grid(grid: HeightGrid) -> Self {
        let mut w = Self::empty();
        w.lo = grid.lo;
        w.hi = grid.hi;
        w.names.push("cloud");
        w.grid = Some(grid);
        w
    }

    pub fn part_names(&self) -> &[&'static str] {
        &self.names
    }

    /// Mission-frame bounding box (lo, hi); `None` for no wreck.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        (self.lo.x <= self.hi.x).then_some((self.lo, self.hi))
    }

    fn cast(&self, o: &Vec3, d: &Vec3, t_min: f64, t_max: f64) -> Option<(f64, Vec3, u8)> {
        slab(o, d, &self.lo, &self.hi, t_min, t_max)?;
        let mut best: Option<(f64, Vec3, u8)> = None;
        let mut limit = t_max;
        for p in &self.parts {
            if let Some((t, n)) = p.cast(o, d, t_min, limit) {
                limit = t;
                best = Some((t, n, p.id));
            }
        }
        if let Some(g) = &self.grid
            && let Some((t, n)) = g.cast(o, d, t_min, limit)
        {
            best = Some((t, n, 0));
        }
        best
    }
}

/// Seabed plus wreck.
#[derive(Debug, Clone)]
pub struct World {
    pub seabed: Seabed,
    pub wreck: Wreck,
}

impl World {
    /// Builds the site; `cloud` supplies the mission-frame points of a
    /// `kind = "cloud"` wreck (see [`crate::load_cloud_xyz`]).
    pub fn new(seabed_cfg: &SeabedConfig, wreck_cfg: &WreckConfig, cloud: Option<&[Vec3]>) -> Self {
        let seabed = Seabed::new(seabed_cfg, [wreck_cfg.east_m, wreck_cfg.north_m]);
        let wreck = match wreck_cfg.kind {
            WreckKind::Aircraft => Wreck::aircraft(wreck_cfg, &seabed),
            WreckKind::Cloud => cloud
                .and_then(|pts| HeightGrid::from_points(pts, wreck_cfg.cloud_cell_m))
                .map_or_else(Wreck::empty, Wreck::from_grid),
            WreckKind::None => Wreck::empty(),
        };
        Self { seabed, wreck }
    }

    /// First surface hit by the ray `o + t d` (d unit) within `(t_min, t_max]`.
    pub fn cast(&self, o: &Vec3, d: &Vec3, t_min: f64, t_max: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut limit = t_max;
        if let Some((t, n, id)) = self.wreck.cast(o, d, t_min, limit) {
            let p = o + d * t;
            // Parts buried below the seabed are not visible.
            if p.z >= self.seabed.height(p.x, p.y) {
                limit = t;
                best = Some(Hit { t, point: p, normal: n, surface: Surface::Wreck(id) });
            }
        }
        if let Some(t) = self.seabed.cast(o, d, t_min, limit) {
            let p = o + d * t;
            best = Some(Hit {
                t,
                point: p,
                normal: self.seabed.normal(p.x, p.y),
                surface: Surface::Seabed,
            });
        }
        best.map(|mut h| {
            if h.normal.dot(d) > 0.0 {
                h.normal = -h.normal;
            }
            h
        })
    }

    /// Height of the top surface (seabed or wreck) under a horizontal position.
    pub fn top_height(&self, x: f64, y: f64) -> f64 {
        let o = Vec3::new(x, y, 0.0);
        let d = Vec3::new(0.0, 0.0, -1.0);
        self.cast(&o, &d, 0.0, 1e5).map_or_else(|| self.seabed.height(x, y), |h| h.point.z)
    }

    /// Distance from a point to the surface it is said to lie on: vertical
    /// for the seabed, Euclidean for a procedural wreck part.
    pub fn distance_to(&self, p: &Vec3, surface: Surface) -> f64 {
        match surface {
            Surface::Seabed => (p.z - self.seabed.height(p.x, p.y)).abs(),
            Surface::Wreck(id) => match self.wreck.parts.iter().find(|q| q.id == id) {
                Some(part) => part.distance(p).abs(),
                None => self
                    .wreck
                    .grid
                    .as_ref()
                    .and_then(|g| g.top(p.x, p.y))
                    .map_or(f64::INFINITY, |z| (p.z - z).abs()),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> World {
        World::new(&SeabedConfig::default(), &WreckConfig::default(), None)
    }

    #[test]
    fn vertical_ray_lands_on_the_seabed() {
        let w = world();
        let o = Vec3::new(30.0, -25.0, -50.0);
        let h = w.cast(&o, &Vec3::new(0.0, 0.0, -1.0), 0.0, 100.0).unwrap();
        assert_eq!(h.surface, Surface::Seabed);
        assert!((h.point.z - w.seabed.height(30.0, -25.0)).abs() < 1e-9);
    }

    #[test]
    fn slanted_rays_stop_on_the_surface_they_report() {
        let w = world();
        let mut wreck_hits = 0;
        for i in 0..2000 {
            let a = (i as f64 / 2000.0 - 0.5) * 2.0;
            let o = Vec3::new(-12.0 + 0.012 * i as f64, -3.0, -51.0);
            let d = Vec3::new(0.3 * a.cos(), a.sin(), -1.0).normalize();
            if let Some(h) = w.cast(&o, &d, 0.0, 20.0) {
                assert!(w.distance_to(&h.point, h.surface) < 1e-6, "{h:?}");
                wreck_hits += usize::from(h.surface != Surface::Seabed);
            }
        }
        assert!(wreck_hits > 100, "{wreck_hits}");
    }

    #[test]
    fn the_wreck_stands_above_the_seabed() {
        let w = world();
        let top = w.top_height(0.0, 0.0);
        let bed = w.seabed.height(0.0, 0.0);
        assert!(top - bed > 1.0, "{top} {bed}");
    }

    #[test]
    fn cloud_wreck_is_hit() {
        let pts: Vec<Vec3> = (0..400)
            .map(|i| Vec3::new(f64::from(i % 20) * 0.05, f64::from(i / 20) * 0.05, -55.0))
            .collect();
        let cfg = WreckConfig { kind: WreckKind::Cloud, ..WreckConfig::default() };
        let w = World::new(&SeabedConfig::default(), &cfg, Some(&pts));
        let h = w.cast(&Vec3::new(0.5, 0.5, -50.0), &Vec3::new(0.0, 0.0, -1.0), 0.0, 20.0).unwrap();
        assert_eq!(h.surface, Surface::Wreck(0));
        assert!((h.point.z + 55.0).abs() < 1e-6);
    }
}
