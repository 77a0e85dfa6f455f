//! Photographs of a synthetic wreck for testing the colouring: a textured
//! surface (seabed and a box-built hull with a fin), a ray-caster that
//! renders it through a distorting lens from cameras at known poses, the
//! cameras written as a photogrammetry solver would export them, and
//! soundings on the same surface.
//!
//! Frames, as a real survey has them. Truth is on the UTM grid. The model
//! frame is scaled, rotated and offset from it (`to_utm`, model → UTM, the
//! placement registration finds); Metashape's chunk frame is another
//! similarity from the model frame (`chunk`, chunk → model). COLMAP's
//! cameras are in the model frame.

pub mod divers;
mod export;
mod render;

pub use self::export::metashape_xml;
pub use self::render::render_scene;
pub use seafuse_core::colour::render_points as render_cloud;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seafuse_core::colour::{Camera, Distortion, Intrinsics, Pose};
use seafuse_core::transform;

type Mat4 = [[f64; 4]; 4];

/// A face of a block: its two sides and the point at (s, t) ∈ [0, 1]² in block coordinates.
type Face<'a> = (f64, f64, &'a dyn Fn(f64, f64) -> [f64; 3]);

/// An upright box: centre of its footprint on the seabed, half sizes along
/// its length and width, height, heading of its length (radians from east,
/// anticlockwise).
#[derive(Debug, Clone, Copy)]
pub struct Block {
    pub centre: [f64; 3],
    pub half: [f64; 2],
    pub height: f64,
    pub heading: f64,
}

impl Block {
    fn in_block(&self, p: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.heading.sin_cos();
        let d = [p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.centre[2]];
        [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
    }

    fn dir_in_block(&self, d: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.heading.sin_cos();
        [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
    }

    fn on_grid(&self, l: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.heading.sin_cos();
        [
            self.centre[0] + c * l[0] - s * l[1],
            self.centre[1] + s * l[0] + c * l[1],
            self.centre[2] + l[2],
        ]
    }

    /// Entry distance of a ray into the box, if it enters it.
    fn hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<f64> {
        let (lo, ld) = (self.in_block(o), self.dir_in_block(d));
        let lo_b = [-self.half[0], -self.half[1], 0.0];
        let hi_b = [self.half[0], self.half[1], self.height];
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            if ld[k].abs() < 1e-12 {
                if lo[k] < lo_b[k] || lo[k] > hi_b[k] {
                    return None;
                }
                continue;
            }
            let (a, b) = ((lo_b[k] - lo[k]) / ld[k], (hi_b[k] - lo[k]) / ld[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        (t0 <= t1 && t0 > 1e-9).then_some(t0)
    }

    fn contains_xy(&self, p: [f64; 3]) -> bool {
        let l = self.in_block(p);
        l[0].abs() <= self.half[0] && l[1].abs() <= self.half[1]
    }
}

/// The scene and everything a colouring test compares against.
#[derive(Debug, Clone)]
pub struct PhotoScene {
    pub seabed_z: f64,
    pub centre: [f64; 2],
    pub blocks: Vec<Block>,
    /// Model frame → UTM (the placement).
    pub to_utm: Mat4,
    /// Metashape chunk frame → model frame.
    pub chunk: Mat4,
    /// The cameras on the UTM grid (truth).
    pub cameras: Vec<Camera>,
    /// Each photograph's exposure and white balance (geometric mean 1).
    pub gains: Vec<[f64; 3]>,
    /// Photogrammetry points in the model frame, with their colours.
    pub model: Vec<[f64; 3]>,
    pub model_colours: Vec<[u8; 3]>,
    /// Soundings: where they truly are on the surface, and as measured (UTM).
    pub soundings_true: Vec<[f64; 3]>,
    pub soundings: Vec<[f64; 3]>,
}

/// A similarity: scale, yaw about z, tilt about x, then offset.
pub fn similarity(scale: f64, yaw: f64, tilt: f64, offset: [f64; 3]) -> Mat4 {
    let (sy, cy) = yaw.sin_cos();
    let (st, ct) = tilt.sin_cos();
    let rz = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]];
    let rx = [[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]];
    let r: [[f64; 3]; 3] =
        [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| rz[i][k] * rx[k][j]).sum()));
    [0, 1, 2, 3].map(|i| {
        if i == 3 {
            [0.0, 0.0, 0.0, 1.0]
        } else {
            [scale * r[i][0], scale * r[i][1], scale * r[i][2], offset[i]]
        }
    })
}

/// The lens every scene camera has: 240×180 pixels, 62° across, with
/// barrel distortion and a decentred principal point.
pub fn scene_lens() -> Intrinsics {
    Intrinsics {
        width: 240,
        height: 180,
        fx: 200.0,
        fy: 200.0,
        skew: 0.0,
        cx: 122.3,
        cy: 88.6,
        distortion: Distortion {
            radial: [-0.12, 0.045, 0.0, 0.0],
            rational: [0.0; 3],
            tangential: [0.0012, -0.0008],
        },
    }
}

impl PhotoScene {
    /// The scene with `rings` of 12 cameras around the hull and 4 above it,
    /// soundings every ~`sounding_step` metres.
    pub fn new(seed: u64, rings: usize, sounding_step: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (e0, n0, zb) = (452_310.0, 3_968_540.0, -57.0);
        let heading = 0.5;
        let hull = Block { centre: [e0, n0, zb], half: [3.0, 0.8], height: 1.6, heading };
        let fin_at = hull.on_grid([-2.4, 0.0, 1.6]);
        let fin = Block { centre: fin_at, half: [0.5, 0.1], height: 1.0, heading };
        let blocks = vec![hull, fin];
        let to_utm = similarity(1.25, 2.1, 0.03, [e0 - 3.0, n0 + 2.0, zb + 0.5]);
        let chunk = similarity(3.0, -0.7, 0.2, [0.4, -1.1, 0.2]);
        let lens = scene_lens();
        let mut cameras = Vec::new();
        let target = [e0, n0, zb + 0.6];
        for ring in 0..rings {
            let (radius, height) = (4.2 + 1.3 * ring as f64, 2.4 + 0.9 * ring as f64);
            for k in 0..12 {
                let a = (k as f64 + 0.5 * ring as f64) * std::f64::consts::TAU / 12.0;
                let c = [e0 + radius * a.cos(), n0 + radius * a.sin(), zb + height];
                cameras.push(Camera {
                    label: format!("IMG_{:04}", cameras.len()),
                    intrinsics: lens,
                    pose: Pose::looking_at(c, target),
                });
            }
        }
        for k in 0..4 {
            let along = -3.0 + 2.0 * k as f64;
            let c = hull.on_grid([along, 0.3, 5.0]);
            let t = hull.on_grid([along * 0.9, 0.0, 0.0]);
            cameras.push(Camera {
                label: format!("IMG_{:04}", cameras.len()),
                intrinsics: lens,
                pose: Pose::looking_at(c, t),
            });
        }
        let mut gains: Vec<[f64; 3]> = (0..cameras.len())
            .map(|_| {
                let e: f64 = rng.gen_range(-0.25..0.25);
                [0, 1, 2].map(|_| e + rng.gen_range(-0.05..0.05))
            })
            .collect();
        let mean =
            [0, 1, 2].map(|k| gains.iter().map(|g| g[k]).sum::<f64>() / gains.len().max(1) as f64);
        for g in &mut gains {
            *g = [0, 1, 2].map(|k| (g[k] - mean[k]).exp());
        }
        let mut scene = PhotoScene {
            seabed_z: zb,
            centre: [e0, n0],
            blocks,
            to_utm,
            chunk,
            cameras,
            gains,
            model: Vec::new(),
            model_colours: Vec::new(),
            soundings_true: Vec::new(),
            soundings: Vec::new(),
        };
        let from_utm = transform::inverse(&to_utm).unwrap_or(transform::IDENTITY);
        for p in scene.surface_points(0.04, &mut rng) {
            scene.model.push(transform::apply(&from_utm, p));
            scene.model_colours.push(scene.texture(p).map(|v| v.round().clamp(0.0, 255.0) as u8));
        }
        for p in scene.surface_points(sounding_step, &mut rng) {
            let noise = [0, 1, 2].map(|_| rng.gen_range(-0.015..0.015));
            scene.soundings.push([p[0] + noise[0], p[1] + noise[1], p[2] + noise[2]]);
            scene.soundings_true.push(p);
        }
        scene
    }

    /// Points on the visible surface (seabed within 6 m, the blocks' tops
    /// and sides), jittered on a grid of `step` metres.
    fn surface_points(&self, step: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        let n = (12.0 / step) as i64;
        for i in 0..n {
            for j in 0..n {
                let p = [
                    self.centre[0] - 6.0 + (i as f64 + rng.gen_range(0.2..0.8)) * step,
                    self.centre[1] - 6.0 + (j as f64 + rng.gen_range(0.2..0.8)) * step,
                    self.seabed_z,
                ];
                if !self.blocks.iter().any(|b| b.contains_xy(p)) {
                    out.push(p);
                }
            }
        }
        for (bi, b) in self.blocks.iter().enumerate() {
            let (l, w, h) = (2.0 * b.half[0], 2.0 * b.half[1], b.height);
            let count = |a: f64| ((a / step).ceil() as i64).max(1);
            let faces: [Face; 5] = [
                (l, w, &|s, t| [-b.half[0] + s * l, -b.half[1] + t * w, h]),
                (l, h, &|s, t| [-b.half[0] + s * l, -b.half[1], t * h]),
                (l, h, &|s, t| [-b.half[0] + s * l, b.half[1], t * h]),
                (w, h, &|s, t| [-b.half[0], -b.half[1] + s * w, t * h]),
                (w, h, &|s, t| [b.half[0], -b.half[1] + s * w, t * h]),
            ];
            for (a, c, at) in faces {
                let (na, nc) = (count(a), count(c));
                for i in 0..na {
                    for j in 0..nc {
                        let s = (i as f64 + rng.gen_range(0.2..0.8)) / na as f64;
                        let t = (j as f64 + rng.gen_range(0.2..0.8)) / nc as f64;
                        let p = b.on_grid(at(s, t));
                        // A face inside another block (the fin's foot on the hull's top) is not surface.
                        let buried = self.blocks.iter().enumerate().any(|(k, o)| {
                            k != bi && o.contains_xy(p) && {
                                let lz = o.in_block(p)[2];
                                lz > 1e-6 && lz < o.height - 1e-6
                            }
                        });
                        let top_under = bi == 0
                            && (h - at(s, t)[2]).abs() < 1e-9
                            && self.blocks.iter().skip(1).any(|o| o.contains_xy(p));
                        if !buried && !top_under {
                            out.push(p);
                        }
                    }
                }
            }
        }
        out
    }

    /// The true colour of the surface at a UTM point: smooth stripes in
    /// different hues on the seabed and on the wreck.
    pub fn texture(&self, p: [f64; 3]) -> [f64; 3] {
        let (x, y, z) = (p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.seabed_z);
        if z < 0.01 {
            [
                150.0 + 45.0 * (1.9 * x).sin(),
                130.0 + 40.0 * (1.3 * y + 0.5 * x).sin(),
                90.0 + 30.0 * (2.3 * (x - y)).cos(),
            ]
        } else {
            [
                120.0 + 90.0 * (2.2 * x + 1.1 * z).sin(),
                80.0 + 50.0 * (1.7 * y - 2.0 * z).cos(),
                60.0 + 40.0 * (3.1 * z + x).sin(),
            ]
        }
    }

    /// The nearest surface along a ray (UTM origin and unit direction).
    pub fn cast(&self, o: [f64; 3], d: [f64; 3]) -> Option<f64> {
        let mut best = None::<f64>;
        if d[2] < -1e-12 {
            let t = (self.seabed_z - o[2]) / d[2];
            if t > 0.0 {
                best = Some(t);
            }
        }
        for b in &self.blocks {
            if let Some(t) = b.hit(o, d) {
                best = Some(best.map_or(t, |x: f64| x.min(t)));
            }
        }
        best
    }

    /// Whether camera `ci` truly sees the surface point `p`: in its image
    /// and nothing on the line of sight in front of it.
    pub fn sees(&self, ci: usize, p: [f64; 3]) -> bool {
        self.hidden_by(ci, p) == Some(0.0)
    }

    /// How far in front of the surface point `p` the nearest surface on
    /// camera `ci`'s line of sight is (0 when nothing is, to 5 mm); `None`
    /// when `p` is outside the camera's image.
    pub fn hidden_by(&self, ci: usize, p: [f64; 3]) -> Option<f64> {
        let cam = self.cameras.get(ci)?;
        cam.project(p)?;
        let c = cam.pose.centre;
        let v = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let dist = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let d = v.map(|x| x / dist);
        Some(self.cast(c, d).map_or(0.0, |t| if t >= dist - 0.005 { 0.0 } else { dist - t }))
    }

    /// Camera `ci` in the model frame (where the solver would have put it).
    pub fn camera_in_model(&self, ci: usize) -> Option<Camera> {
        let from_utm = transform::inverse(&self.to_utm)?;
        let c = self.cameras.get(ci)?;
        Some(Camera { pose: c.pose.moved(&from_utm)?, ..c.clone() })
    }
}
