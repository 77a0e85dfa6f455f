//! The divers' photogrammetry (PG) model of the wreck: dense, coloured
//! points on every surface a camera could see from above and from four
//! oblique directions, with a little noise, in a local frame.
//!
//! # Local frame
//! `mission = origin + Rz(yaw) · (local / scale)`, where `origin` is the wreck
//! centre on the mean seabed plus `photogrammetry.origin_offset_m` (mission
//! frame: east, north, up) and `Rz(yaw)` turns counter-clockwise seen from
//! above by `photogrammetry.yaw_deg`. So with `yaw_deg = 180` the model's x
//! axis points west. Local z is up. [`PgModel::local_to_utm`] gives the same as
//! a 4×4 matrix onto (easting, northing, z up = −depth); it includes the
//! UTM grid convergence and point scale (~0.9996), so it is a similarity,
//! not a rigid transform.

use std::io::{BufWriter, Write};
use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::SimError;
use crate::geo::GridMap;
use crate::scenario::Scenario;
use crate::world::{Surface, Vec3, World};

/// The photogrammetry cloud and where it sits.
#[derive(Debug, Clone)]
pub struct PgModel {
    /// Points in the local frame, metres.
    pub points: Vec<[f32; 3]>,
    pub colours: Vec<[u8; 3]>,
    /// Which surface each point came from (truth; not in the PLY).
    pub surfaces: Vec<Surface>,
    /// Local frame origin in the mission frame.
    pub origin: Vec3,
    pub yaw: f64,
    pub scale: f64,
    /// Mission frame to UTM grid.
    pub grid: GridMap,
}

impl PgModel {
    /// Local point to mission frame.
    pub fn to_mission(&self, p: &Vec3) -> Vec3 {
        self.origin + self.rotation() * (p / self.scale)
    }

    fn rotation(&self) -> Matrix3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw).into_inner()
    }

    /// Local (x, y, z, 1) to (easting, northing, z up, 1).
    pub fn local_to_utm(&self) -> Matrix4<f64> {
        let r = self.rotation() / self.scale;
        let mut local_to_mission = Matrix4::identity();
        local_to_mission.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        local_to_mission.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.origin);
        let j = &self.grid.jacobian;
        let o = &self.grid.origin_utm;
        #[rustfmt::skip]
        let mission_to_utm = Matrix4::new(
            j[0][0], j[0][1], 0.0, o[0],
            j[1][0], j[1][1], 0.0, o[1],
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        mission_to_utm * local_to_mission
    }

    /// Row-major 4×4 of [`PgModel::local_to_utm`].
    pub fn local_to_utm_rows(&self) -> [[f64; 4]; 4] {
        seafuse_core::transform::from_matrix(&self.local_to_utm())
    }

    /// Binary little-endian PLY: float x, y, z; uchar red, green, blue.
    pub fn write_ply(&self, path: &Path) -> Result<(), SimError> {
        let err = |source| SimError::Write { path: path.to_path_buf(), source };
        let mut w = BufWriter::new(std::fs::File::create(path).map_err(err)?);
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment seafuse-sim photogrammetry model, local frame, metres\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
            self.points.len()
        )
        .map_err(err)?;
        let mut rec = [0u8; 15];
        for (p, c) in self.points.iter().zip(&self.colours) {
            rec[0..4].copy_from_slice(&p[0].to_le_bytes());
            rec[4..8].copy_from_slice(&p[1].to_le_bytes());
            rec[8..12].copy_from_slice(&p[2].to_le_bytes());
            rec[12..15].copy_from_slice(c);
            w.write_all(&rec).map_err(err)?;
        }
        w.flush().map_err(err)
    }
}

/// Cheap smooth pattern in [0, 1] for colour variation.
fn pattern(p: &Vec3, scale: f64) -> f64 {
    let a = (p.x * 1.7 / scale).sin() * (p.y * 1.3 / scale + 0.7).cos();
    let b = ((p.x + p.y) * 0.9 / scale + p.z * 2.1 / scale).sin();
    (0.5 + 0.3 * a + 0.2 * b).clamp(0.0, 1.0)
}

fn colour(rng: &mut impl Rng, p: &Vec3, surface: Surface) -> [u8; 3] {
    let jitter = |rng: &mut dyn rand::RngCore| -> f64 { rng.gen_range(-12.0..12.0) };
    let (base, alt) = match surface {
        // Rust through orange-brown, with grey-green marine growth.
        Surface::Wreck(_) => ([128.0, 62.0, 30.0], [92.0, 98.0, 78.0]),
        // Sand, darker in ripple troughs.
        Surface::Seabed => ([196.0, 178.0, 132.0], [150.0, 136.0, 104.0]),
    };
    let u = pattern(p, if matches!(surface, Surface::Seabed) { 0.4 } else { 0.8 });
    let mut out = [0u8; 3];
    for (i, o) in out.iter_mut().enumerate() {
        let v = base[i] * (1.0 - u) + alt[i] * u + jitter(rng);
        *o = v.clamp(0.0, 255.0) as u8;
    }
    out
}

/// Builds the PG model of the scenario's wreck.
pub fn generate(scenario: &Scenario, world: &World, grid: &GridMap) -> PgModel {
    let cfg = &scenario.photogrammetry;
    let mut rng = crate::sensors::rng_for(scenario.seed, "photogrammetry");
    let centre = [scenario.wreck.east_m, scenario.wreck.north_m];
    let ground = world.seabed.mean_height(centre[0], centre[1]);
    let origin = Vec3::new(centre[0], centre[1], ground) + Vec3::from(cfg.origin_offset_m);
    let yaw = cfg.yaw_deg.to_radians();
    let (lo, hi) = world.wreck.bounds().unwrap_or((
        Vec3::new(centre[0] - 5.0, centre[1] - 5.0, ground - 1.0),
        Vec3::new(centre[0] + 5.0, centre[1] + 5.0, ground + 1.0),
    ));
    let margin = cfg.margin_m;
    let top = hi.z + 2.0;
    let near_wreck = |p: &Vec3| {
        p.x >= lo.x - margin && p.x <= hi.x + margin && p.y >= lo.y - margin && p.y <= hi.y + margin
    };
    let mut model = PgModel {
        points: Vec::new(),
        colours: Vec::new(),
        surfaces: Vec::new(),
        origin,
        yaw,
        scale: cfg.scale,
        grid: *grid,
    };
    let mask = NearMask::new(world, &lo, &hi, margin);
    let rot_inv = Rotation3::from_axis_angle(&Vector3::z_axis(), -yaw).into_inner();
    // Nadir view at the full spacing; four obliques at 45° see the sides,
    // sampled more sparsely so the tops are not doubly dense.
    let tilt = 45f64.to_radians();
    let views: [(Vec3, f64, bool); 5] = [
        (Vec3::new(0.0, 0.0, -1.0), 1.0, true),
        (Vec3::new(tilt.sin(), 0.0, -tilt.cos()), 1.6, false),
        (Vec3::new(-tilt.sin(), 0.0, -tilt.cos()), 1.6, false),
        (Vec3::new(0.0, tilt.sin(), -tilt.cos()), 1.6, false),
        (Vec3::new(0.0, -tilt.sin(), -tilt.cos()), 1.6, false),
    ];
    for (d, spacing_factor, keep_seabed) in views {
        let step = cfg.spacing_m * spacing_factor;
        let nx = ((hi.x - lo.x + 2.0 * margin) / step).ceil() as usize + 1;
        let ny = ((hi.y - lo.y + 2.0 * margin) / step).ceil() as usize + 1;
        // Start each ray above the footprint cell it is aimed at.
        let back = (top - (lo.z - 1.0)) / -d.z;
        for j in 0..ny {
            for i in 0..nx {
                let target = Vec3::new(
                    lo.x - margin + i as f64 * step,
                    lo.y - margin + j as f64 * step,
                    top,
                );
                let o = target - d * (top - ground + 0.5) / -d.z;
                let Some(h) = world.cast(&o, &d, 0.0, back + 20.0) else { continue };
                if !near_wreck(&h.point) {
                    continue;
                }
                if h.surface == Surface::Seabed && !keep_seabed {
                    continue;
                }
                if h.surface == Surface::Seabed && !mask.contains(&h.point) {
                    continue;
                }
                let n = cfg.noise_m;
                let noisy = h.point
                    + Vec3::new(
                        n * Distribution::<f64>::sample(&StandardNormal, &mut rng),
                        n * Distribution::<f64>::sample(&StandardNormal, &mut rng),
                        n * Distribution::<f64>::sample(&StandardNormal, &mut rng),
                    );
                let local = rot_inv * (noisy - origin) * cfg.scale;
                model.points.push([local.x as f32, local.y as f32, local.z as f32]);
                model.colours.push(colour(&mut rng, &h.point, h.surface));
                model.surfaces.push(h.surface);
            }
        }
    }
    model
}

/// Cells of the footprint within `margin` of the wreck's outline, so the
/// model's seabed follows the wreck rather than its bounding box.
struct NearMask {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    near: Vec<bool>,
}

impl NearMask {
    fn new(world: &World, lo: &Vec3, hi: &Vec3, margin: f64) -> Self {
        let cell = 0.2;
        let x0 = lo.x - margin - cell;
        let y0 = lo.y - margin - cell;
        let nx = ((hi.x - lo.x + 2.0 * margin) / cell).ceil() as usize + 3;
        let ny = ((hi.y - lo.y + 2.0 * margin) / cell).ceil() as usize + 3;
        let mut wreck = vec![false; nx * ny];
        let has_wreck = world.wreck.bounds().is_some();
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (x0 + (i as f64 + 0.5) * cell, y0 + (j as f64 + 0.5) * cell);
                wreck[j * nx + i] =
                    !has_wreck || world.top_height(x, y) > world.seabed.height(x, y) + 0.1;
            }
        }
        let r = (margin / cell).ceil() as isize;
        let mut near = vec![false; nx * ny];
        for j in 0..ny as isize {
            for i in 0..nx as isize {
                if !wreck[j as usize * nx + i as usize] {
                    continue;
                }
                for dj in -r..=r {
                    for di in -r..=r {
                        let (a, b) = (i + di, j + dj);
                        if a < 0 || b < 0 || a >= nx as isize || b >= ny as isize {
                            continue;
                        }
                        if ((di * di + dj * dj) as f64).sqrt() * cell <= margin {
                            near[b as usize * nx + a as usize] = true;
                        }
                    }
                }
            }
        }
        Self { x0, y0, cell, nx, ny, near }
    }

    fn contains(&self, p: &Vec3) -> bool {
        let fi = (p.x - self.x0) / self.cell;
        let fj = (p.y - self.y0) / self.cell;
        if fi < 0.0 || fj < 0.0 {
            return false;
        }
        let (i, j) = (fi as usize, fj as usize);
        i < self.nx && j < self.ny && self.near.get(j * self.nx + i).copied().unwrap_or(false)
    }
}
