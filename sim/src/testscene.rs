//! Deterministic synthetic scenes with known truth, for the registration's
//! tests, benches and examples: a sloping, rippled seabed with an aircraft
//! wreck (fuselage, wings with one broken off, engines, broken-off tail with
//! fin), a dense photogrammetry-like model in a local frame, and multibeam
//! soundings ray-cast from survey lines (4 m apart, 6 m altitude, 120° swath,
//! range noise growing with beam angle) reported in a UTM-like frame that is
//! rotated and offset from the model's.
//!
//! Unlike the [`Simulation`](crate::Simulation) it has no vehicle, sensors
//! or wire formats: a scene is soundings and a model in one call, cheap
//! enough for a unit test and fixed by its seed alone.

use seafuse_core::cloud::{PointCloud, ScalarKind};
use seafuse_core::registration::{rotation_error_deg, transform_point};

/// SplitMix64: tiny, seedable, identical on every platform.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x5EAF_05E0_D00D_F00D)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// What kind of site the soundings see.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Site {
    /// The wreck on its seabed (the model's site).
    Wreck,
    /// Flat, featureless seabed under both model and soundings.
    Flat,
    /// Soundings from somewhere else entirely: rolling hills, no wreck.
    Elsewhere,
    /// The wreck's imprint sunk into the seabed instead of standing on it
    /// (a scour pit, a hull that has settled and left its mould): nothing
    /// stands proud of the seabed, so the shape alone says the model's up
    /// is the other way.
    Pit,
}

#[derive(Debug, Clone, Copy)]
pub struct SceneParams {
    pub seed: u64,
    pub site: Site,
    /// Model sampling spacing and half-extent (x, y) around the wreck, metres.
    pub model_spacing: f64,
    pub model_half: [f64; 2],
    pub model_noise: f64,
    /// Survey area half-extent, line spacing, altitude, swath and beams.
    pub survey_half: f64,
    pub line_spacing: f64,
    pub altitude: f64,
    pub swath_deg: f64,
    pub beams: usize,
    /// Distance between pings along a line, metres.
    pub ping_spacing: f64,
    /// Range noise at nadir (1 sigma), metres; grows as 1 / cos(beam angle).
    pub range_noise: f64,
    /// Where the range-noise draws come from. `None`: the scene's own
    /// generator, so each scene has one draw tied to its seed. `Some(k)`: a
    /// generator of their own, so the same wreck, survey and truth can be
    /// measured over many noise draws (an estimator's spread, not one draw).
    pub noise_seed: Option<u64>,
    pub drop_half_lines: bool,
    pub crosshatch: bool,
    /// Model frame → sounding frame: yaw (degrees), then offset (metres), then the UTM base.
    pub yaw_deg: f64,
    pub offset: [f64; 3],
    pub utm_base: [f64; 3],
}

impl SceneParams {
    /// A small scene for tests (~50k soundings, ~60k model points), seeded
    /// yaw in [-180°, 180°) and offset up to 20 m.
    pub fn small(seed: u64) -> Self {
        let mut r = Rng::new(seed.wrapping_mul(7919));
        let yaw_deg = r.range(-180.0, 180.0);
        let a = r.range(0.0, 2.0 * std::f64::consts::PI);
        let d = r.range(0.0, 20.0);
        SceneParams {
            seed,
            site: Site::Wreck,
            model_spacing: 0.08,
            model_half: [14.0, 12.0],
            model_noise: 0.005,
            survey_half: 14.0,
            line_spacing: 4.0,
            altitude: 6.0,
            swath_deg: 120.0,
            beams: 96,
            ping_spacing: 0.2,
            range_noise: 0.02,
            noise_seed: None,
            drop_half_lines: false,
            crosshatch: false,
            yaw_deg,
            offset: [d * a.cos(), d * a.sin(), r.range(-2.0, 2.0)],
            utm_base: [456_000.0, 3_980_000.0, -60.0],
        }
    }

    /// Bench-sized: ~500k soundings, ~400k model points.
    pub fn large(seed: u64) -> Self {
        SceneParams {
            model_spacing: 0.042,
            survey_half: 16.0,
            beams: 256,
            ping_spacing: 0.15,
            range_noise: 0.05,
            ..SceneParams::small(seed)
        }
    }
}

/// A scene with its truth.
#[derive(Debug, Clone)]
pub struct Scene {
    pub model: PointCloud,
    pub soundings: PointCloud,
    /// 4×4 row-major: soundings frame → model frame.
    pub truth: [[f64; 4]; 4],
    /// The wreck's centre in the sounding frame (where translation error is measured).
    pub wreck_in_soundings: [f64; 3],
}

#[derive(Debug, Clone, Copy)]
struct Terrain {
    site: Site,
    slope: [f64; 2],
    ripple_dir: f64,
    ripple_len: f64,
    ripple_amp: f64,
    wreck_heading: f64,
    tail_angle: f64,
}

impl Terrain {
    fn new(site: Site, r: &mut Rng) -> Self {
        Terrain {
            site,
            slope: [r.range(-0.06, 0.06), r.range(-0.06, 0.06)],
            ripple_dir: r.range(0.0, std::f64::consts::PI),
            ripple_len: r.range(0.9, 1.6),
            ripple_amp: r.range(0.03, 0.07),
            wreck_heading: r.range(-0.5, 0.5),
            tail_angle: r.range(0.3, 0.6),
        }
    }

    fn seabed(&self, x: f64, y: f64) -> f64 {
        match self.site {
            Site::Flat => 0.0,
            Site::Elsewhere => 1.2 * (x / 4.0).sin() * (y / 5.0 + 0.7).cos() + 0.1 * x,
            Site::Wreck | Site::Pit => {
                let (s, c) = self.ripple_dir.sin_cos();
                self.slope[0] * x
                    + self.slope[1] * y
                    + self.ripple_amp
                        * (2.0 * std::f64::consts::PI * (x * c + y * s) / self.ripple_len).sin()
                    + 0.15 * (x / 7.0 + 0.3).sin() * (y / 9.0).cos()
            }
        }
    }

    /// Top of the wreck at (x, y) if any part is there, absolute height.
    fn wreck(&self, x: f64, y: f64) -> Option<f64> {
        if self.site != Site::Wreck {
            return None;
        }
        let base = self.seabed(0.0, 0.0);
        let (s, c) = self.wreck_heading.sin_cos();
        let (xw, yw) = (c * x + s * y, -s * x + c * y);
        let z0 = base + 0.5;
        let mut top: Option<f64> = None;
        let mut put = |h: f64| top = Some(top.map_or(h, |t: f64| t.max(h)));
        // Fuselage: nose taper forward, tail cone aft, broken off at -7 m.
        if (-7.0..=5.5).contains(&xw) {
            let r = if xw > 3.5 {
                1.1 * (1.0 - ((xw - 3.5) / 2.0).powi(2)).max(0.0).sqrt()
            } else if xw < -4.0 {
                1.1 - 0.5 * (-4.0 - xw) / 3.0
            } else {
                1.1
            };
            if yw.abs() < r {
                put(z0 + (r * r - yw * yw).sqrt());
            }
        }
        // Wings, slightly swept; the starboard one broken off beyond 5 m.
        let sweep = 0.12 * yw.abs();
        if (-0.5 + sweep..=1.7 + sweep * 0.5).contains(&xw) && yw.abs() <= 7.5 && yw > -5.0 {
            put(z0 + 0.2 - 0.02 * yw.abs());
        }
        // Engines.
        for yc in [3.2, -3.2] {
            let d = yw - yc;
            if (0.3..=3.3).contains(&xw) && d.abs() < 0.55 {
                put(z0 - 0.1 + (0.55 * 0.55 - d * d).sqrt());
            }
        }
        // The broken tail, lying off to one side at an angle, with its fin up.
        let (ts, tc) = self.tail_angle.sin_cos();
        let (a, b) = (tc * (xw + 10.0) + ts * (yw - 1.8), -ts * (xw + 10.0) + tc * (yw - 1.8));
        if a.abs() <= 1.5 && b.abs() < 0.7 {
            put(base + 0.3 + (0.49 - b * b).sqrt());
        }
        if (-1.4..=-0.6).contains(&a) && b.abs() < 2.2 {
            put(base + 0.45);
        }
        if (-1.4..=-0.4).contains(&a) && b.abs() < 0.08 {
            put(base + 1.0 + 0.8 * (a + 1.4));
        }
        top
    }

    fn height(&self, x: f64, y: f64) -> f64 {
        let s = self.seabed(x, y);
        if self.site == Site::Pit {
            let wreck = Terrain { site: Site::Wreck, ..*self };
            let base = wreck.seabed(0.0, 0.0);
            return s - wreck.wreck(x, y).map_or(0.0, |w| (w - base).max(0.0));
        }
        self.wreck(x, y).map_or(s, |w| w.max(s))
    }
}

/// Builds a scene; identical output for identical parameters.
pub fn generate(p: &SceneParams) -> Scene {
    let mut r = Rng::new(p.seed);
    let site = match p.site {
        Site::Flat | Site::Pit => p.site,
        Site::Wreck | Site::Elsewhere => Site::Wreck,
    };
    let site_terrain = Terrain::new(site, &mut r);
    let sounding_terrain = Terrain { site: p.site, ..site_terrain };

    // Model: jittered grid over the wreck and surrounding seabed.
    let nx = (2.0 * p.model_half[0] / p.model_spacing) as usize;
    let ny = (2.0 * p.model_half[1] / p.model_spacing) as usize;
    let mut positions = Vec::with_capacity(nx * ny);
    let mut colours = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let x = -p.model_half[0] + (ix as f64 + r.uniform()) * p.model_spacing;
            let y = -p.model_half[1] + (iy as f64 + r.uniform()) * p.model_spacing;
            let h = site_terrain.height(x, y);
            let z = h + p.model_noise * r.normal();
            positions.push([x, y, z]);
            let shade = (120.0 + 60.0 * (z - site_terrain.seabed(x, y))).clamp(0.0, 255.0) as u8;
            colours.push([shade, shade / 2 + 60, 90]);
            // Photogrammetry sees the wreck's sides too: fill height steps with wall points,
            // each where the surface crosses its height between the two grid points. Put
            // halfway across instead, they lie on the chord of a curved flank (up to a
            // centimetre inside the fuselage's and the nose's), a model surface the
            // soundings never see, which shifts every estimator's answer towards the
            // shrunken nose.
            for (dx, dy) in [(p.model_spacing, 0.0), (0.0, p.model_spacing)] {
                let step = site_terrain.height(x + dx, y + dy) - h;
                let walls = (step.abs() / p.model_spacing) as usize;
                for k in 1..walls {
                    let f = k as f64 / walls as f64;
                    let wz = h + step * f;
                    let s = crossing(&site_terrain, [x, y], [dx, dy], wz, step > 0.0);
                    let wz = wz + p.model_noise * r.normal();
                    positions.push([x + s * dx, y + s * dy, wz]);
                    colours.push([shade, shade, shade]);
                }
            }
        }
    }
    let model =
        PointCloud { positions, colours: Some(colours), normals: None, attributes: Vec::new() };

    // Soundings, first in the model frame, by ray casting beams from survey lines.
    let mut soundings = Vec::new();
    let mut pings = Vec::new();
    let mut beams = Vec::new();
    let line_dir = r.range(0.0, std::f64::consts::PI);
    let half_swath = (p.swath_deg * 0.5).to_radians();
    let directions: &[f64] =
        if p.crosshatch { &[0.0, std::f64::consts::FRAC_PI_2] } else { &[0.0] };
    let mut ping_no = 0u32;
    // After the line direction the scene's generator draws only range noise,
    // so a generator of its own changes the draws and nothing else.
    let mut own_noise =
        p.noise_seed.map(|k| Rng::new(k.wrapping_mul(0xA24B_AED4_963E_E407) ^ p.seed));
    for &extra in directions {
        let (s, c) = (line_dir + extra).sin_cos();
        let along = [c, s];
        let across = [-s, c];
        let lines = (2.0 * p.survey_half / p.line_spacing).round() as usize + 1;
        for line in 0..lines {
            if p.drop_half_lines && line % 2 == 1 {
                continue;
            }
            let u = -p.survey_half + line as f64 * p.line_spacing;
            let n_pings = (2.0 * p.survey_half / p.ping_spacing) as usize;
            for k in 0..n_pings {
                let v = -p.survey_half + k as f64 * p.ping_spacing;
                let vx = u * across[0] + v * along[0];
                let vy = u * across[1] + v * along[1];
                let vz = sounding_terrain.seabed(vx, vy) + p.altitude;
                for b in 0..p.beams {
                    let angle = -half_swath + 2.0 * half_swath * (b as f64 + 0.5) / p.beams as f64;
                    let (sa, ca) = angle.sin_cos();
                    let d = [sa * across[0], sa * across[1], -ca];
                    let Some(t) = cast(&sounding_terrain, [vx, vy, vz], d, p.altitude) else {
                        continue;
                    };
                    let draw = own_noise.as_mut().unwrap_or(&mut r).normal();
                    let t = t + p.range_noise / ca * draw;
                    soundings.push([vx + t * d[0], vy + t * d[1], vz + t * d[2]]);
                    pings.push(ping_no as f64);
                    beams.push(b as f64);
                }
                ping_no += 1;
            }
        }
    }

    // Model frame → sounding (UTM-like) frame.
    let yaw = p.yaw_deg.to_radians();
    let (s, c) = yaw.sin_cos();
    let t = [p.offset[0] + p.utm_base[0], p.offset[1] + p.utm_base[1], p.offset[2] + p.utm_base[2]];
    let fwd = |q: [f64; 3]| [c * q[0] - s * q[1] + t[0], s * q[0] + c * q[1] + t[1], q[2] + t[2]];
    let positions: Vec<[f64; 3]> = soundings.iter().map(|&q| fwd(q)).collect();
    // Inverse: q = Rᵀ (p − t).
    let truth = [
        [c, s, 0.0, -(c * t[0] + s * t[1])],
        [-s, c, 0.0, -(-s * t[0] + c * t[1])],
        [0.0, 0.0, 1.0, -t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let wreck_in_soundings = fwd([0.0, 0.0, site_terrain.height(0.0, 0.0)]);
    let mut cloud = PointCloud::from_positions(positions);
    // Both vectors have one entry per sounding by construction.
    let _ = cloud.set_attribute("ping", ScalarKind::U32, pings);
    let _ = cloud.set_attribute("beam", ScalarKind::U16, beams);
    Scene { model, soundings: cloud, truth, wreck_in_soundings }
}

/// Fraction of the way from `a` to `a + d` (horizontally) at which the
/// terrain's height crosses `z`, found by bisection; `rising`: the height at
/// `a` is below `z` and at the far end above it (else the other way). A
/// vertical step is found to within 1/4096 of the way, wherever it lies.
fn crossing(terrain: &Terrain, a: [f64; 2], d: [f64; 2], z: f64, rising: bool) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..12 {
        let mid = 0.5 * (lo + hi);
        let below = terrain.height(a[0] + mid * d[0], a[1] + mid * d[1]) < z;
        if below == rising {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Distance along `d` from `o` to the terrain surface, or `None` if the beam
/// misses within the sonar's range.
fn cast(terrain: &Terrain, o: [f64; 3], d: [f64; 3], altitude: f64) -> Option<f64> {
    let max_range = 10.0 * altitude / 6.0 * 1.5;
    let above = |t: f64| o[2] + t * d[2] - terrain.height(o[0] + t * d[0], o[1] + t * d[1]);
    // Nothing stands more than ~4 m proud of the seabed: start the march there.
    let mut t = ((altitude - 4.0) / -d[2]).max(0.1);
    let step = 0.1;
    let mut prev = t;
    if above(t) <= 0.0 {
        return Some(t);
    }
    while t < max_range {
        prev = t;
        t += step;
        if above(t) <= 0.0 {
            break;
        }
    }
    if t >= max_range {
        return None;
    }
    let (mut lo, mut hi) = (prev, t);
    for _ in 0..7 {
        let mid = 0.5 * (lo + hi);
        if above(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Rotation error (degrees) and translation error at the wreck (metres) of
/// an estimated transform against the scene's truth.
pub fn errors(scene: &Scene, estimate: &[[f64; 4]; 4]) -> (f64, f64) {
    let rot = rotation_error_deg(estimate, &scene.truth);
    let a = transform_point(estimate, scene.wreck_in_soundings);
    let b = transform_point(&scene.truth, scene.wreck_in_soundings);
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    (rot, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_model_point_lies_on_the_surface_the_soundings_see() {
        let p = SceneParams { model_noise: 0.0, ..SceneParams::small(4) };
        let scene = generate(&p);
        let mut r = Rng::new(p.seed);
        let terrain = Terrain::new(Site::Wreck, &mut r);
        // A wall point sits where the height crosses it: within the
        // bisection's reach along the grid line, the surface is above it on
        // one side and below it on the other (for a top point, at it).
        let reach = 2.0 * p.model_spacing / 4096.0;
        let (mut walls, mut off) = (0, Vec::new());
        for q in &scene.model.positions {
            let h = terrain.height(q[0], q[1]);
            if (h - q[2]).abs() < 1e-9 {
                continue;
            }
            walls += 1;
            let brackets = |d: [f64; 2]| {
                let a = terrain.height(q[0] - reach * d[0], q[1] - reach * d[1]) - q[2];
                let b = terrain.height(q[0] + reach * d[0], q[1] + reach * d[1]) - q[2];
                a * b <= 0.0
            };
            if !brackets([1.0, 0.0]) && !brackets([0.0, 1.0]) {
                off.push(*q);
            }
        }
        assert!(walls > 1000, "the wreck's sides are sampled: {walls}");
        assert!(
            off.is_empty(),
            "{} of {walls} wall points off the surface, e.g. {:?}",
            off.len(),
            off.first()
        );
    }

    #[test]
    fn a_noise_seed_redraws_the_noise_and_nothing_else() {
        let scene = |noise_seed, range_noise| {
            generate(&SceneParams { noise_seed, range_noise, ..SceneParams::small(3) })
        };
        let (own, a, b) = (scene(None, 0.02), scene(Some(1), 0.02), scene(Some(2), 0.02));
        assert_eq!(a.model.positions, own.model.positions);
        assert_eq!(a.truth, own.truth);
        assert_eq!(a.wreck_in_soundings, own.wreck_in_soundings);
        assert_eq!(a.soundings.len(), own.soundings.len());
        assert_ne!(a.soundings.positions, own.soundings.positions);
        assert_ne!(a.soundings.positions, b.soundings.positions);
        assert_eq!(scene(Some(1), 0.02).soundings.positions, a.soundings.positions);
        // Without noise the draws do not matter: the same rays hit the same seabed.
        assert_eq!(scene(Some(1), 0.0).soundings.positions, scene(None, 0.0).soundings.positions);
    }
}
