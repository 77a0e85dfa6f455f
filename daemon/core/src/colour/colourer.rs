//! The colouring pass: every camera in turn, its photograph decoded once,
//! the soundings within its range tested against its depth buffer and
//! sampled; then the gains and the blend (see the module doc of `colour`).
//!
//! Everything here is on one frame in metres (the cameras moved onto the
//! soundings' grid before the call), shifted to a local origin so that the
//! search trees can hold `f32`.

use super::blend::{self, View, ViewStore};
use super::camera::Camera;
use super::image::{ImageError, ImageSource};
use super::visibility::DepthBuffer;
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::num::NonZero;

type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// Per point: its normal and whether it is known (0 not yet, 1 found, 2 none).
type NormalCache = [([f32; 3], u8)];

/// Each sounding's nearest model point within the normals' reach, found on
/// first need and kept: it does not depend on the camera, and every camera
/// that sees the sounding asks for it.
struct NearestCache(Vec<u32>);

impl NearestCache {
    const NOT_YET: u32 = u32::MAX;
    const NONE: u32 = u32::MAX - 1;

    fn new(n: usize) -> Self {
        NearestCache(vec![Self::NOT_YET; n])
    }

    fn get(&mut self, i: usize, tree: &Tree, at: &[f32; 3], reach: f64) -> Option<u32> {
        let slot = self.0.get_mut(i)?;
        if *slot == Self::NOT_YET {
            *slot = match nearest_within(tree, at, reach) {
                Some(item) if item < Self::NONE => item,
                _ => Self::NONE,
            };
        }
        (*slot != Self::NONE).then_some(*slot)
    }
}

/// The bounds of a usable view and the working resolution of visibility.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourParams {
    /// Soundings nearer the camera than this, or farther, are not coloured
    /// by it (metres): too close is out of focus, too far is lost in the
    /// water's turbidity and backscatter.
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// The widest angle between the surface normal and the line of sight.
    pub max_incidence_deg: f64,
    /// A sounding is seen when at most `depth_tolerance_m +
    /// depth_tolerance_rel · range` behind the photogrammetry surface: the
    /// two surveys disagree by decimetres (the survey's PG–MBES RMSE was
    /// 0.2 m), and a sounding a little under the model is not hidden by it.
    pub depth_tolerance_m: f64,
    pub depth_tolerance_rel: f64,
    /// Deeper than the nearest surface by at most this (metres, plus 0.2 %
    /// of the range) is on it whichever way it faces: the sampling of a
    /// surface seen obliquely and the soundings' noise.
    pub front_margin_m: f64,
    /// Surfaces whose normals differ by less than this are one surface.
    pub same_surface_deg: f64,
    /// Views kept and blended per sounding (1..=4).
    pub views: usize,
    /// Cells along the longer side of each camera's depth buffer.
    pub buffer_cells: u32,
    /// Pixels from the image's edge not sampled (vignetting, the
    /// distortion model's weakest region).
    pub edge_margin_px: f64,
    /// Model points for a sounding's surface normal, and how near the
    /// nearest must be for the normal to count (metres).
    pub normal_neighbours: usize,
    pub normal_max_distance_m: f64,
}

impl Default for ColourParams {
    fn default() -> Self {
        ColourParams {
            min_range_m: 0.2,
            max_range_m: 10.0,
            max_incidence_deg: 75.0,
            depth_tolerance_m: 0.1,
            depth_tolerance_rel: 0.02,
            front_margin_m: 0.01,
            same_surface_deg: 30.0,
            views: 3,
            buffer_cells: 400,
            edge_margin_px: 2.0,
            normal_neighbours: 12,
            normal_max_distance_m: 0.5,
        }
    }
}

/// How much of the survey the photographs coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Coverage {
    pub soundings: usize,
    /// Coloured by at least one view.
    pub coloured: usize,
    /// Inside some camera's image and range, but hidden from every one,
    /// seen only at too steep an angle, or only where the images are masked.
    pub hidden: usize,
    /// In no camera's image within its range.
    pub unseen: usize,
    /// Cameras whose photograph was used; cameras without one (none in the folder).
    pub images_used: usize,
    pub images_missing: usize,
    /// Cameras skipped without decoding: no sounding in their view.
    pub images_idle: usize,
}

impl Coverage {
    pub fn fraction_coloured(&self) -> f64 {
        if self.soundings == 0 { 0.0 } else { self.coloured as f64 / self.soundings as f64 }
    }
}

/// The colours, how many views each took, and what stands behind them.
#[derive(Debug, Clone)]
pub struct Colouring {
    pub colours: Vec<Option<[u8; 3]>>,
    /// Views blended into each sounding's colour (0 = not coloured).
    pub views: Vec<u8>,
    /// Per camera and channel, the exposure gain applied.
    pub gains: Vec<[f64; 3]>,
    pub store: ViewStore,
    pub coverage: Coverage,
}

impl Colouring {
    /// The cameras (indices into the call's list) whose views coloured sounding `i`.
    pub fn cameras_of(&self, i: usize) -> impl Iterator<Item = u32> + '_ {
        self.store.views(i).iter().map(|v| v.camera)
    }
}

/// Why colouring stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ColourError {
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(
        "{label}: the photograph is {got_w}×{got_h} pixels, the camera was calibrated for {want_w}×{want_h}"
    )]
    Size { label: String, got_w: u32, got_h: u32, want_w: u32, want_h: u32 },
    #[error("{0}")]
    Params(String),
}

fn local(points: &[[f64; 3]], origin: [f64; 3]) -> Vec<[f32; 3]> {
    points.iter().map(|p| [0, 1, 2].map(|k| (p[k] - origin[k]) as f32)).collect()
}

/// The typical model point spacing: the median nearest-neighbour distance
/// over up to 2000 points.
fn spacing(tree: &Tree, points: &[[f32; 3]]) -> f64 {
    let step = (points.len() / 2000).max(1);
    let Some(two) = NonZero::new(2) else { return 0.05 };
    let mut d: Vec<f32> = points
        .iter()
        .step_by(step)
        .filter_map(|p| {
            tree.nearest_n::<SquaredEuclidean>(p, two).get(1).map(|n| n.distance.sqrt())
        })
        .collect();
    d.sort_by(f32::total_cmp);
    d.get(d.len() / 2).map_or(0.05, |v| f64::from(*v).max(1e-4))
}

/// The nearest point within `reach` of `p`. Bounded rather than
/// `nearest_one`: most soundings of a dive lie metres off the model, and
/// an unbounded search from there visits much of the tree.
fn nearest_within(tree: &Tree, p: &[f32; 3], reach: f64) -> Option<u32> {
    let one = NonZero::new(1)?;
    let r2 = (reach * reach) as f32;
    tree.nearest_n_within::<SquaredEuclidean>(p, r2, one, false).first().map(|n| n.item)
}

/// The model surface's normal near `p` (unit, sign arbitrary), from the
/// plane through its nearest model points; `None` with no model near.
fn normal(
    tree: &Tree,
    model: &[[f32; 3]],
    p: &[f32; 3],
    params: &ColourParams,
) -> Option<Vector3<f64>> {
    let k = NonZero::new(params.normal_neighbours.max(3))?;
    let reach = params.normal_max_distance_m;
    // Bounded by the reach: a plane through points farther away than that
    // is not this surface's, and an unbounded search from a sounding
    // metres off the model visits much of the tree.
    let near = tree.nearest_n_within::<SquaredEuclidean>(p, (reach * reach) as f32, k, true);
    if near.len() < 3 {
        return None;
    }
    let pts: Vec<Vector3<f64>> = near
        .iter()
        .filter_map(|n| model.get(n.item as usize))
        .map(|q| Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2])))
        .collect();
    let mean = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts.iter().fold(Matrix3::zeros(), |c, q| c + (q - mean) * (q - mean).transpose());
    let eig = SymmetricEigen::new(cov);
    let (i, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let n = eig.eigenvectors.column(i).into_owned();
    (n.norm() > 0.5).then(|| n.normalize())
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The normal at point `i` of a cloud, found on first need and kept.
fn cached_normal(
    cache: &mut NormalCache,
    i: usize,
    tree: &Tree,
    model: &[[f32; 3]],
    at: &[f32; 3],
    params: &ColourParams,
) -> Option<[f64; 3]> {
    let slot = cache.get_mut(i)?;
    if slot.1 == 0 {
        *slot = match normal(tree, model, at, params) {
            Some(n) => ([n.x as f32, n.y as f32, n.z as f32], 1),
            None => ([0.0; 3], 2),
        };
    }
    (slot.1 == 1).then(|| slot.0.map(f64::from))
}

/// Whether the camera sees a sounding at `(u, v, depth, range)` whose
/// local position is `here` and normal `own`. The sounding stands for the
/// photogrammetry surface nearest it (the two surveys disagree by
/// decimetres); that surface is seen when it is the nearest in the depth
/// buffer within a few centimetres, or a little deeper when the nearest is
/// the same surface seen obliquely: facing the same way and in its plane.
/// A face turned another way (the foot of a wall) or parallel but off its
/// plane (the far side of a fin) hides it.
#[allow(clippy::too_many_arguments)]
fn seen_through(
    buffer: &DepthBuffer,
    (u, v, depth, range): (f64, f64, f64, f64),
    own: Option<[f64; 3]>,
    nearest: Option<u32>,
    camera: &Camera,
    (tree, model, model_normals): (&Tree, &[[f32; 3]], &mut NormalCache),
    origin: [f64; 3],
    params: &ColourParams,
) -> bool {
    let Some((front, point)) = buffer.front(u, v) else { return true };
    let margin = params.front_margin_m + 0.002 * range;
    let tolerance = params.depth_tolerance_m + params.depth_tolerance_rel * range;
    let to_world = |q: &[f32; 3]| [0, 1, 2].map(|k| f64::from(q[k]) + origin[k]);
    let Some(q) = nearest.and_then(|i| model.get(i as usize).copied()) else {
        // Off the model: its own depth, with the tolerance.
        return depth <= front + tolerance;
    };
    let Some((_, _, q_depth)) = camera.project(to_world(&q)) else {
        return depth <= front + tolerance;
    };
    if q_depth <= front + margin {
        return true;
    }
    if q_depth > front + tolerance {
        return false;
    }
    let f = model.get(point as usize).copied().unwrap_or(q);
    let theirs = cached_normal(model_normals, point as usize, tree, model, &f, params);
    let (Some(a), Some(b)) = (own, theirs) else { return false };
    let cos_same = params.same_surface_deg.to_radians().cos();
    let off_plane = dot(a, [0, 1, 2].map(|k| f64::from(f[k] - q[k])));
    dot(a, b).abs() >= cos_same && off_plane.abs() <= margin
}

/// Colours `soundings` from the cameras' photographs, occlusion tested
/// against `model` (the photogrammetry points), all on one frame in metres.
pub fn colour_soundings(
    cameras: &[Camera],
    images: &mut dyn ImageSource,
    model: &[[f64; 3]],
    soundings: &[[f64; 3]],
    params: &ColourParams,
) -> Result<Colouring, ColourError> {
    if !(params.min_range_m >= 0.0 && params.max_range_m > params.min_range_m) {
        return Err(ColourError::Params(format!(
            "range bounds {} .. {} m are empty",
            params.min_range_m, params.max_range_m
        )));
    }
    let n = soundings.len();
    let origin = soundings.first().copied().unwrap_or([0.0; 3]);
    let sound_local = local(soundings, origin);
    let model_local = local(model, origin);
    let sound_tree = Tree::new_from_slice(&sound_local);
    let model_tree = Tree::new_from_slice(&model_local);
    let model_spacing = spacing(&model_tree, &model_local);
    let mut store = ViewStore::new(n, params.views);
    let mut in_view = vec![false; n];
    // Normals are found on first need (most soundings of a dive are seen by
    // no camera): 0 not yet, 1 found, 2 none.
    let mut normals: Vec<([f32; 3], u8)> = vec![([0.0; 3], 0); n];
    let mut model_normals: Vec<([f32; 3], u8)> = vec![([0.0; 3], 0); model.len()];
    let mut nearest = NearestCache::new(n);
    let cos_max = params.max_incidence_deg.to_radians().cos();
    let mut coverage = Coverage { soundings: n, ..Default::default() };
    let reach = params.max_range_m as f32;
    for (ci, camera) in cameras.iter().enumerate() {
        let Ok(cam_index) = u32::try_from(ci) else { break };
        let intr = &camera.intrinsics;
        let c = camera.pose.centre;
        let c_local = [0, 1, 2].map(|k| (c[k] - origin[k]) as f32);
        let margin = params.edge_margin_px;
        let inside = |u: f64, v: f64| {
            u >= margin
                && v >= margin
                && u < f64::from(intr.width) - margin
                && v < f64::from(intr.height) - margin
        };
        let mut candidates = Vec::new();
        for nn in sound_tree.within_unsorted::<SquaredEuclidean>(&c_local, reach * reach) {
            let i = nn.item as usize;
            let Some(p) = soundings.get(i) else { continue };
            let Some((u, v, depth)) = camera.project(*p) else { continue };
            let range = f64::from(nn.distance).sqrt();
            if !inside(u, v) || range < params.min_range_m || range > params.max_range_m {
                continue;
            }
            if let Some(seen) = in_view.get_mut(i) {
                *seen = true;
            }
            candidates.push((i, u, v, depth, range));
        }
        if candidates.is_empty() {
            coverage.images_idle += 1;
            continue;
        }
        let mut buffer = DepthBuffer::new(intr, params.buffer_cells);
        for nn in model_tree.within_unsorted::<SquaredEuclidean>(&c_local, reach * reach) {
            if let Some(q) = model.get(nn.item as usize)
                && let Some((u, v, depth)) = camera.project(*q)
            {
                buffer.splat(u, v, depth, model_spacing, nn.item);
            }
        }
        let Some(image) = images.image(camera)? else {
            coverage.images_missing += 1;
            continue;
        };
        if (image.width, image.height) != (intr.width, intr.height) {
            return Err(ColourError::Size {
                label: camera.label.clone(),
                got_w: image.width,
                got_h: image.height,
                want_w: intr.width,
                want_h: intr.height,
            });
        }
        coverage.images_used += 1;
        for (i, u, v, depth, range) in candidates {
            let Some(p) = soundings.get(i) else { continue };
            let here = sound_local.get(i).copied().unwrap_or([0.0; 3]);
            let own = cached_normal(&mut normals, i, &model_tree, &model_local, &here, params);
            let near = nearest.get(i, &model_tree, &here, params.normal_max_distance_m);
            let seen = seen_through(
                &buffer,
                (u, v, depth, range),
                own,
                near,
                camera,
                (&model_tree, &model_local, &mut model_normals),
                origin,
                params,
            );
            if !seen {
                continue;
            }
            let sight = [0, 1, 2].map(|k| (c[k] - p[k]) / range.max(1e-9));
            // No model surface near: no angle to bound, all views equal on it.
            let cos = own.map_or(1.0, |nv| dot(nv, sight).abs());
            if cos < cos_max {
                continue;
            }
            let Some(rgb) = image.sample(u, v) else { continue };
            let weight = (cos / (range * range)) as f32;
            store.offer(
                i,
                View {
                    camera: cam_index,
                    weight,
                    rgb: rgb.map(|x| x.round().clamp(0.0, 255.0) as u8),
                },
            );
        }
    }
    let gains = blend::exposure_gains(&store, cameras.len());
    let mut colours = Vec::with_capacity(n);
    let mut views = Vec::with_capacity(n);
    for (i, seen) in in_view.iter().enumerate() {
        let v = store.views(i);
        let colour = blend::blend(v, &gains);
        match (colour, seen) {
            (Some(_), _) => coverage.coloured += 1,
            (None, true) => coverage.hidden += 1,
            (None, false) => coverage.unseen += 1,
        }
        colours.push(colour);
        views.push(if colour.is_some() { v.len() as u8 } else { 0 });
    }
    Ok(Colouring { colours, views, gains, store, coverage })
}
