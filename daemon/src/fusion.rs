//! Fusion of soundings with the photogrammetry (PG) model: per sounding,
//! the model's colour where the two meet, the signed distance to the model
//! surface, and which model point it was compared with.
//!
//! The model is prepared once ([`FusionModel::new`]): points shifted to a
//! local origin (f32 work, see [`crate::cloud`]), a k-d tree, and one
//! surface normal per point. Normals come from the file when it has them
//! (photogrammetry software writes outward normals); otherwise from the
//! covariance of the points in the point's voxel and its 26 neighbours
//! (voxel = 4 × point spacing, so the plane sees a few hundred points and
//! the model's own noise averages out).
//!
//! Sign: the distance is `n · (p − q)`, with `q` the nearest model point
//! and `n` its normal, so it is positive when the sounding lies above or
//! outside the model surface. Estimated normals point up; where the surface
//! is steep (a hull side, |n_z| < 0.3) up means little, so they point away
//! from the centroid of the model within about a metre and a quarter (5 × 5
//! × 5 cells of 0.5 m), which lies inside the hull the points enclose.
//!
//! Pure: no I/O, deterministic (the tree and the voxel order depend only
//! on the input order).

use crate::cloud::PointCloud;
use crate::onboard::TrackState;
use crate::registration::kdtree::Tree;
use crate::registration::normals::normal_of;
use crate::registration::par;
use crate::registration::voxel::{self, Moments, VoxelGrid};

/// How far a sounding may be from the model and still be fused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionParams {
    /// Soundings whose nearest model point is within this distance take its
    /// colour, metres.
    pub colour_distance: f64,
    /// Soundings whose nearest model point is within this distance get a
    /// signed distance (they are "over the model"); beyond it they are
    /// unmatched. Wider than `colour_distance` so that a changed wreck
    /// (a collapsed plate, new sediment) still yields a distance.
    pub max_distance: f64,
}

impl Default for FusionParams {
    fn default() -> Self {
        FusionParams { colour_distance: 0.1, max_distance: 1.0 }
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum FusionError {
    #[error("the model has too few points ({0}, need 10)")]
    EmptyModel(usize),
    #[error("fusion.{field} = {value}: must be a positive number of metres")]
    BadParam { field: &'static str, value: f64 },
}

/// One sounding's match against the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    /// Index of the nearest model point in the model cloud as given.
    pub index: u32,
    /// Straight-line distance to that point, metres.
    pub nearest: f32,
    /// Signed distance to the model surface along its normal, metres
    /// (positive = above / outside the model).
    pub distance: f32,
    /// The model point's colour, when within `colour_distance` and the model has colours.
    pub colour: Option<[u8; 3]>,
    /// Scatter of the model's points about the local plane (1 sigma, metres):
    /// the model's own uncertainty at this place.
    pub model_sigma: f32,
}

/// The PG model prepared for fusion.
#[derive(Debug)]
pub struct FusionModel {
    /// Absolute coordinates of the local origin.
    pub origin: [f64; 3],
    points: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    sigma: Vec<f32>,
    colours: Option<Vec<[u8; 3]>>,
    tree: Tree,
    /// Cells of `max_distance` holding model points, with the box their
    /// points span. The distance from a sounding to the nearest box among
    /// its 27 neighbouring cells is a lower bound on its distance to the
    /// model; beyond `max_distance` the tree is not asked. That matters: a
    /// nearest-point query a metre off a dense surface (2 cm spacing) visits
    /// thousands of points, and most soundings near the model's edge are
    /// such queries.
    occupied: voxel::KeyMap<[[f32; 3]; 2]>,
    /// Estimated spacing of the model's points, metres.
    pub spacing: f64,
    params: FusionParams,
}

/// Steeper than this (|n_z| below it), a normal is oriented outwards rather than up.
const STEEP_NZ: f32 = 0.3;
/// Cell of the coarse grid that says where the inside of a steep face is, metres.
const COARSE_CELL: f32 = 0.5;

impl FusionModel {
    pub fn new(cloud: &PointCloud, params: FusionParams) -> Result<Self, FusionError> {
        for (field, value) in
            [("colour_distance", params.colour_distance), ("max_distance", params.max_distance)]
        {
            if !(value.is_finite() && value > 0.0) {
                return Err(FusionError::BadParam { field, value });
            }
        }
        if cloud.len() < 10 {
            return Err(FusionError::EmptyModel(cloud.len()));
        }
        let origin = cloud.centre();
        let points = cloud.local_f32(origin);
        let spacing = f64::from(voxel::surface_spacing(&points)).max(1e-3);
        let size = (4.0 * spacing) as f32;
        let grid = VoxelGrid::from_points(&points, size);
        let coarse = VoxelGrid::from_points(&points, COARSE_CELL.max(4.0 * size));
        let planes = voxel_planes(&grid, &coarse);
        let mut normals = Vec::with_capacity(points.len());
        let mut sigma = Vec::with_capacity(points.len());
        for p in &points {
            let slot = grid.index.get(&voxel::pack(voxel::voxel_of(*p, size)));
            let (n, s) = slot
                .and_then(|&i| planes.get(i as usize))
                .copied()
                .unwrap_or(([0.0, 0.0, 1.0], size));
            normals.push(n);
            sigma.push(s);
        }
        // Normals the model came with win: the photogrammetry knows which side the camera saw.
        if let Some(given) = &cloud.normals
            && given.len() == points.len()
        {
            for (n, g) in normals.iter_mut().zip(given) {
                let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                if len.is_finite() && len > 1e-6 {
                    *n = g.map(|v| v / len);
                }
            }
        }
        let colours = cloud.colours.clone().filter(|c| c.len() == points.len());
        let tree = Tree::new(&points);
        let reach = params.max_distance as f32;
        let mut occupied: voxel::KeyMap<[[f32; 3]; 2]> = Default::default();
        for p in &points {
            let b = occupied.entry(voxel::pack(voxel::voxel_of(*p, reach))).or_insert([*p, *p]);
            for k in 0..3 {
                b[0][k] = b[0][k].min(p[k]);
                b[1][k] = b[1][k].max(p[k]);
            }
        }
        Ok(FusionModel { origin, points, normals, sigma, colours, tree, occupied, spacing, params })
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn params(&self) -> FusionParams {
        self.params
    }

    /// The model's scatter about its local plane at each of its points (1
    /// sigma, metres), in the order of the cloud given: what a fused
    /// sounding's `model_sigma` is, for callers that matched by index.
    pub fn model_sigmas(&self) -> &[f32] {
        &self.sigma
    }

    /// The model point's normal (unit), as used for the signed distance.
    pub fn normal(&self, index: usize) -> Option<[f32; 3]> {
        self.normals.get(index).copied()
    }

    /// Fuses one sounding given in the model's frame (absolute coordinates,
    /// z up). `None` when no model point is within `max_distance`.
    pub fn fuse(&self, p: [f64; 3]) -> Option<Fused> {
        let local = [0, 1, 2].map(|k| (p[k] - self.origin[k]) as f32);
        if !local.iter().all(|v| v.is_finite()) {
            return None;
        }
        let reach = self.params.max_distance as f32;
        let c = voxel::voxel_of(local, reach);
        let near = (-1..=1).any(|dz| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    self.occupied.get(&voxel::pack([c[0] + dx, c[1] + dy, c[2] + dz])).is_some_and(
                        |b| {
                            let d2: f32 = (0..3)
                                .map(|k| (b[0][k] - local[k]).max(local[k] - b[1][k]).max(0.0))
                                .map(|d| d * d)
                                .sum();
                            d2 <= reach * reach
                        },
                    )
                })
            })
        });
        if !near {
            return None;
        }
        let (i, d2) = self.tree.nearest(&local)?;
        let nearest = d2.max(0.0).sqrt();
        if f64::from(nearest) > self.params.max_distance {
            return None;
        }
        let (q, n) = (self.points.get(i)?, self.normals.get(i)?);
        let distance =
            (local[0] - q[0]) * n[0] + (local[1] - q[1]) * n[1] + (local[2] - q[2]) * n[2];
        let colour = self
            .colours
            .as_ref()
            .filter(|_| f64::from(nearest) <= self.params.colour_distance)
            .and_then(|c| c.get(i).copied());
        Some(Fused {
            index: u32::try_from(i).ok()?,
            nearest,
            distance,
            colour,
            model_sigma: self.sigma.get(i).copied().unwrap_or(0.0),
        })
    }

    /// [`FusionModel::fuse`] for every position, in order, spread over the
    /// cores in fixed runs (`registration::par`; each position on its own,
    /// so the result does not depend on how many cores there are).
    pub fn fuse_all(&self, positions: &[[f64; 3]]) -> Vec<Option<Fused>> {
        self.fuse_all_with(positions, par::threads())
    }

    fn fuse_all_with(&self, positions: &[[f64; 3]], threads: usize) -> Vec<Option<Fused>> {
        let runs = par::map_chunks_with(positions, FUSE_RUN, threads, |run| {
            run.iter().map(|p| self.fuse(*p)).collect::<Vec<_>>()
        });
        runs.into_iter().flatten().collect()
    }
}

/// Positions per run of [`FusionModel::fuse_all`]: fewer than this are
/// fused on the calling thread, where starting threads would cost more.
const FUSE_RUN: usize = 20_000;

/// Normal (oriented, see the module doc) and plane scatter per voxel.
fn block(grid: &VoxelGrid, ijk: [i32; 3], r: i32) -> Moments {
    let mut m = Moments::default();
    for dz in -r..=r {
        for dy in -r..=r {
            for dx in -r..=r {
                if let Some(n) = grid.get([ijk[0] + dx, ijk[1] + dy, ijk[2] + dz]) {
                    m.merge(n);
                }
            }
        }
    }
    m
}

fn voxel_planes(grid: &VoxelGrid, coarse: &VoxelGrid) -> Vec<([f32; 3], f32)> {
    let mut out = Vec::with_capacity(grid.len());
    for ijk in &grid.ijk {
        let near = block(grid, *ijk, 1);
        let (mut n, _) = normal_of(&near);
        let c = near.covariance();
        // Smallest eigenvalue = variance along the normal: n^T C n.
        let var = n[0] as f64 * (c[0] * n[0] as f64 + c[1] * n[1] as f64 + c[2] * n[2] as f64)
            + n[1] as f64 * (c[1] * n[0] as f64 + c[3] * n[1] as f64 + c[4] * n[2] as f64)
            + n[2] as f64 * (c[2] * n[0] as f64 + c[4] * n[1] as f64 + c[5] * n[2] as f64);
        if n[2].abs() < STEEP_NZ {
            let here = near.centroid();
            let wide = block(coarse, voxel::voxel_of(here, coarse.size), 2).centroid();
            let out_dir = [0, 1, 2].map(|k| here[k] - wide[k]);
            if out_dir[0] * n[0] + out_dir[1] * n[1] + out_dir[2] * n[2] < 0.0 {
                n = n.map(|v| -v);
            }
        }
        out.push((n, var.max(0.0).sqrt() as f32));
    }
    out
}

/// One `/registration/correction` message, the fields fusion needs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Correction {
    pub time_utc_ns: i64,
    pub accepted: bool,
    pub state: String,
    /// Row-major 4×4: raw sounding (easting, northing, z up) to corrected,
    /// on the UTM grid (`onboard::tracker`'s `C = P · T`).
    pub transform: [[f64; 4]; 4],
    pub fitness: Option<f64>,
    pub inlier_rmse: Option<f64>,
    /// Drift of the correction, m/s (easting, northing, up); zero when not logged.
    pub drift_mps: [f64; 3],
    /// How far ahead the drift is carried, s (unbounded when not logged).
    pub max_extrapolation_s: f64,
}

/// Parses one correction message (the fields of
/// [`crate::onboard::tracker::Update`]); the error names the field.
pub fn parse_correction(v: &serde_json::Value) -> Result<Correction, String> {
    let time_utc_ns = v
        .get("time_utc_ns")
        .and_then(serde_json::Value::as_i64)
        .ok_or("time_utc_ns: missing or not an integer")?;
    let accepted = v.get("accepted").and_then(serde_json::Value::as_bool).unwrap_or(false);
    let state = v.get("state").and_then(serde_json::Value::as_str).unwrap_or("").to_string();
    let mut transform = [[0.0; 4]; 4];
    let t = v.get("transform").and_then(serde_json::Value::as_array);
    match t {
        Some(t) if t.len() == 16 => {
            for (k, x) in t.iter().enumerate() {
                let x = x.as_f64().filter(|x| x.is_finite());
                let x = x.ok_or_else(|| format!("transform[{k}]: not a finite number"))?;
                if let Some(cell) = transform.get_mut(k / 4).and_then(|r| r.get_mut(k % 4)) {
                    *cell = x;
                }
            }
        }
        // A rejected attempt may carry no transform; it is never applied.
        _ if !accepted => transform = crate::transform::IDENTITY,
        _ => return Err("transform: expected 16 numbers (row-major 4x4)".into()),
    }
    let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    let mut drift_mps = [0.0; 3];
    if let Some(d) = v.get("drift_mps").filter(|d| !d.is_null()) {
        let d = d.as_array().filter(|d| d.len() == 3).ok_or("drift_mps: expected 3 numbers")?;
        for (k, (x, out)) in d.iter().zip(&mut drift_mps).enumerate() {
            *out = x
                .as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("drift_mps[{k}]: not a finite number"))?;
        }
    }
    let max_extrapolation_s = match v.get("max_extrapolation_s").filter(|x| !x.is_null()) {
        None => f64::INFINITY,
        Some(x) => x
            .as_f64()
            .filter(|x| *x >= 0.0)
            .ok_or("max_extrapolation_s: expected a number of seconds >= 0")?,
    };
    Ok(Correction {
        time_utc_ns,
        accepted,
        state,
        transform,
        fitness: num("fitness"),
        inlier_rmse: num("inlier_rmse"),
        drift_mps,
        max_extrapolation_s,
    })
}

/// How far ahead of a ping its correction may look for a later update,
/// data time: `/mbes/fused`'s fixed lag on board, and what a finished log
/// assumes (the service's defaults, [`LookAhead::service_default`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LookAhead {
    lag_ns: i64,
    /// The look-ahead of a ping whose latest accepted update is older than the lag.
    return_ns: i64,
    /// How far the fallback across a gap may look (`/mbes/fused`: its wait; a
    /// finished log: any distance).
    reach: Reach,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reach {
    Wait,
    Unbounded,
}

impl LookAhead {
    /// `lag_s` ahead of each ping (0: none, the causal carry-forward), or
    /// `return_wait_s` (never less than `lag_s`) for a ping whose latest
    /// accepted update is older than `lag_s`: back over the model after a
    /// turn or a loss. `lag_s` 0 is the causal rule whatever `return_wait_s`.
    pub fn new(lag_s: f64, return_wait_s: f64) -> Self {
        let seconds = |x: f64| if x.is_finite() { x.max(0.0) } else { 0.0 };
        let lag_s = seconds(lag_s);
        let return_s = if lag_s > 0.0 { seconds(return_wait_s).max(lag_s) } else { 0.0 };
        LookAhead {
            lag_ns: (lag_s * 1e9).round() as i64,
            return_ns: (return_s * 1e9).round() as i64,
            reach: Reach::Wait,
        }
    }

    /// The service's `fused_lag_s` and `fused_return_wait_s` defaults, for
    /// a finished log (which, having no lag, also falls back across a gap
    /// of any length: [`CorrectionTrack::smoothed_at`]).
    pub fn service_default() -> Self {
        let d = seafuse_config::OnboardConfig::default();
        LookAhead { reach: Reach::Unbounded, ..Self::new(d.fused_lag_s, d.fused_return_wait_s) }
    }

    /// The longest look-ahead, seconds.
    pub fn longest_s(&self) -> f64 {
        self.return_ns as f64 * 1e-9
    }

    /// How far a ping at `t` looks ahead, given the latest accepted update
    /// at or before it: the lag, or the return wait when that update is
    /// older than the lag.
    pub fn wait_ns(&self, earlier_ns: Option<i64>, t: i64) -> i64 {
        match earlier_ns {
            Some(a) if t.saturating_sub(a) > self.lag_ns => self.return_ns,
            _ => self.lag_ns,
        }
    }
}

/// An accepted update, as much of it as a correction needs: what
/// `/mbes/fused` holds on board and a finished log reads back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    pub time_utc_ns: i64,
    /// Row-major 4×4, raw → corrected, at `time_utc_ns`.
    pub transform: [[f64; 4]; 4],
    pub drift_mps: [f64; 3],
    pub max_extrapolation_s: f64,
    /// The tracker was lost between the accepted update before and this one.
    pub after_loss: bool,
}

impl Held {
    pub fn carried(&self) -> Carried<'_> {
        Carried {
            time_utc_ns: self.time_utc_ns,
            transform: &self.transform,
            drift_mps: &self.drift_mps,
            max_extrapolation_s: self.max_extrapolation_s,
        }
    }
}

/// Which updates a smoothed correction came from (indices into the slice).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothed {
    pub correction: [[f64; 4]; 4],
    /// The latest accepted update at or before the ping.
    pub earlier: usize,
    /// The later update carried back to the ping, when it was.
    pub later: Option<usize>,
}

/// The correction of a ping at `t` from accepted updates sorted by time
/// (two at one time: the later in the slice wins), none before the first:
///
/// 1. The latest accepted update within the look-ahead after the ping, and
///    before any later loss of the model, carried back to the ping at its
///    drift rate. An update's transform is its fit at its own (newest) ping,
///    where the map ends and the fitted drift rate extrapolates; carried
///    back seconds, the ping sits inside that fit's map, with the pass's
///    soundings on both sides of it, where the fit is best determined.
///    Over 20 seeds per scenario this takes the p99 from 2.4–2.6 cm (the
///    blend of the updates either side that it replaces) to under 1 cm.
/// 2. When the tracker was lost between the update before the ping and the
///    one after, nobody measured the drift in between: the nearer of the
///    two sides (a loss is declared seconds after the model was left), the
///    update before carried forward, or step 1 from the updates after.
/// 3. With no update within the look-ahead: in a finished log, the nearer
///    of the updates either side of the gap, carried to the ping
///    ([`across_loss`]); on board (which cannot see that far), the update
///    before carried forward, the causal rule.
pub fn smoothed(accepted: &[Held], t: i64, look: LookAhead) -> Option<Smoothed> {
    let n = accepted.partition_point(|h| h.time_utc_ns <= t);
    let earlier = n.checked_sub(1)?;
    let a = accepted.get(earlier)?.carried();
    let wait = look.wait_ns(Some(a.time_utc_ns), t);
    let after = accepted.get(n..).unwrap_or_default();
    let within = |h: &Held| h.time_utc_ns.saturating_sub(t) <= wait;
    // Within the wait and on one side of any loss: the first update after
    // the ping may follow one, those after it may not.
    let chain =
        after.iter().enumerate().take_while(|(k, h)| within(h) && (*k == 0 || !h.after_loss));
    let later = chain.count().checked_sub(1).map(|k| n + k);
    let forward = Smoothed { correction: a.forward_to(t), earlier, later: None };
    let Some(first) = after.first() else { return Some(forward) };
    if let Some(k) = later
        && let Some(h) = accepted.get(k)
    {
        if first.after_loss && !later_is_nearer(a.time_utc_ns, first.time_utc_ns, t) {
            return Some(forward);
        }
        return Some(Smoothed { correction: h.carried().back_to(t), earlier, later });
    }
    if look.reach == Reach::Unbounded {
        let (later, correction) = across_loss(a, first.carried(), t);
        return Some(Smoothed { correction, earlier, later: later.then_some(n) });
    }
    Some(forward)
}

/// Accepted corrections by time. [`Self::at`]: a sounding with ping time t
/// takes the latest accepted update with time ≤ t carried forward to t at
/// its drift rate (the causal rule, [`crate::onboard::tracker::carried_forward`]:
/// `/mbes/fused` on board with `fused_lag_s = 0`), none before the first.
/// [`Self::smoothed_at`]: what a finished log gives it.
#[derive(Debug, Clone)]
pub struct CorrectionTrack {
    accepted: Vec<Held>,
    look: LookAhead,
}

impl Default for CorrectionTrack {
    fn default() -> Self {
        CorrectionTrack::new([])
    }
}

impl CorrectionTrack {
    /// Give it every logged update, not only the accepted ones: the
    /// rejected and not-attempted ones tell where the tracker lost the model.
    pub fn new<'a>(corrections: impl IntoIterator<Item = &'a Correction>) -> Self {
        let mut all: Vec<&Correction> = corrections.into_iter().collect();
        // Stable: two updates at one time keep log order, and the later wins.
        all.sort_by_key(|c| c.time_utc_ns);
        let mut accepted = Vec::new();
        let mut lost = false;
        for c in all {
            if c.accepted {
                accepted.push(Held {
                    time_utc_ns: c.time_utc_ns,
                    transform: c.transform,
                    drift_mps: c.drift_mps,
                    max_extrapolation_s: c.max_extrapolation_s,
                    after_loss: std::mem::take(&mut lost),
                });
            } else if [TrackState::Lost, TrackState::Searching].iter().any(|s| s.name() == c.state)
            {
                lost = true;
            }
        }
        CorrectionTrack { accepted, look: LookAhead::service_default() }
    }

    pub fn is_empty(&self) -> bool {
        self.accepted.is_empty()
    }

    pub fn len(&self) -> usize {
        self.accepted.len()
    }

    /// The correction for a ping at `time_utc_ns`, causal.
    pub fn at(&self, time_utc_ns: i64) -> Option<[[f64; 4]; 4]> {
        let n = self.accepted.partition_point(|c| c.time_utc_ns <= time_utc_ns);
        let c = n.checked_sub(1).and_then(|i| self.accepted.get(i))?;
        Some(c.carried().forward_to(time_utc_ns))
    }

    /// The correction for a ping of a finished log, for `seafuse export`,
    /// `report` and the demo's score: [`smoothed`] with the service's
    /// default look-ahead, so it is what `/mbes/fused` gave the ping on
    /// board wherever an update came within its lag (or return wait).
    /// Where none did, the log looks as far as it must: across a gap of
    /// any length, the nearer of the updates either side.
    ///
    /// Without the rejected and lost updates a log cannot tell a loss;
    /// give [`Self::new`] all of them.
    pub fn smoothed_at(&self, time_utc_ns: i64) -> Option<[[f64; 4]; 4]> {
        smoothed(&self.accepted, time_utc_ns, self.look).map(|s| s.correction)
    }
}

/// A ping at `t` between updates at `a` and `b` is nearer `b` (a tie: `a`).
/// Log times are external input: the differences saturate.
fn later_is_nearer(a: i64, b: i64, t: i64) -> bool {
    b.saturating_sub(t) < t.saturating_sub(a)
}

/// An accepted update as far as carrying it to another time needs.
#[derive(Debug, Clone, Copy)]
pub struct Carried<'a> {
    pub time_utc_ns: i64,
    pub transform: &'a [[f64; 4]; 4],
    pub drift_mps: &'a [f64; 3],
    pub max_extrapolation_s: f64,
}

impl Carried<'_> {
    /// The tracker's causal rule ([`crate::onboard::tracker::Tracker::correction_at`]):
    /// carried forward at its drift rate, never backwards, at most
    /// `max_extrapolation_s`. Log times are external input: the
    /// difference saturates rather than overflow.
    pub fn forward_to(&self, time_utc_ns: i64) -> [[f64; 4]; 4] {
        use crate::onboard::tracker::{carried_forward, extrapolation_s};
        let since = time_utc_ns.saturating_sub(self.time_utc_ns);
        let dt = extrapolation_s(since, self.max_extrapolation_s);
        carried_forward(self.transform, self.drift_mps, dt)
    }

    /// Carried back to an earlier ping at its drift rate (its rate was
    /// fitted over a map that reaches back before it), at most
    /// `max_extrapolation_s`, never forwards.
    pub fn back_to(&self, time_utc_ns: i64) -> [[f64; 4]; 4] {
        use crate::onboard::tracker::{carried_forward, extrapolation_s};
        let before = self.time_utc_ns.saturating_sub(time_utc_ns);
        let dt = -extrapolation_s(before, self.max_extrapolation_s);
        carried_forward(self.transform, self.drift_mps, dt)
    }
}

/// The correction at `time_utc_ns` between two accepted updates `a` and
/// `b` with a loss of the model (or a gap nobody measured) between them:
/// the nearer of the two in time, carried to the ping at its drift rate,
/// `a` forwards (the tracker's rule) or `b` backwards, at most
/// `max_extrapolation_s` either way. Blending would assume the drift stayed
/// smooth through a stretch nobody measured. `true` with the correction
/// when it is `b`'s.
pub fn across_loss(a: Carried<'_>, b: Carried<'_>, time_utc_ns: i64) -> (bool, [[f64; 4]; 4]) {
    if later_is_nearer(a.time_utc_ns, b.time_utc_ns, time_utc_ns) {
        (true, b.back_to(time_utc_ns))
    } else {
        (false, a.forward_to(time_utc_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat coloured patch at z = 10 (UTM-like offsets) and a box standing on it.
    fn plane_model() -> PointCloud {
        let mut pts = Vec::new();
        let mut colours = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                pts.push([500_000.0 + i as f64 * 0.02, 4_000_000.0 + j as f64 * 0.02, 10.0]);
                colours.push([(i % 256) as u8, (j % 256) as u8, 7]);
            }
        }
        let mut c = PointCloud::from_positions(pts);
        c.colours = Some(colours);
        c
    }

    #[test]
    fn signed_distance_is_positive_above_a_flat_model() {
        let m = FusionModel::new(&plane_model(), FusionParams::default()).unwrap();
        let above = m.fuse([500_002.0, 4_000_002.0, 10.3]).unwrap();
        assert!((above.distance - 0.3).abs() < 1e-3, "{above:?}");
        assert!(above.colour.is_none(), "0.3 m is beyond the colour distance");
        let below = m.fuse([500_002.0, 4_000_002.0, 9.95]).unwrap();
        assert!((below.distance + 0.05).abs() < 1e-3, "{below:?}");
        assert_eq!(below.colour, Some([100, 100, 7]));
        assert_eq!(below.index, 100 * 200 + 100);
        assert!(below.model_sigma < 1e-3);
    }

    #[test]
    fn far_soundings_are_unmatched() {
        let m = FusionModel::new(&plane_model(), FusionParams::default()).unwrap();
        assert!(m.fuse([500_002.0, 4_000_002.0, 12.0]).is_none());
        assert!(m.fuse([500_020.0, 4_000_002.0, 10.0]).is_none());
        assert!(m.fuse([f64::NAN, 0.0, 0.0]).is_none());
    }

    #[test]
    fn steep_faces_point_outwards() {
        // A closed box 1 m on a side (sides, top, bottom), centred at the origin.
        let mut pts = Vec::new();
        let s = 0.02;
        let n = 51;
        for i in 0..n {
            for j in 0..n {
                let (u, v) = (-0.5 + i as f64 * s, -0.5 + j as f64 * s);
                for f in [-0.5, 0.5] {
                    pts.push([f, u, v]);
                    pts.push([u, f, v]);
                    pts.push([u, v, f]);
                }
            }
        }
        let m =
            FusionModel::new(&PointCloud::from_positions(pts), FusionParams::default()).unwrap();
        // 0.1 m outside the +x face and 0.1 m inside it.
        let out = m.fuse([0.6, 0.05, 0.05]).unwrap();
        assert!((out.distance - 0.1).abs() < 0.01, "{out:?}");
        let inside = m.fuse([0.4, 0.05, 0.05]).unwrap();
        assert!((inside.distance + 0.1).abs() < 0.01, "{inside:?}");
        let west = m.fuse([-0.6, 0.05, 0.05]).unwrap();
        assert!((west.distance - 0.1).abs() < 0.01, "{west:?}");
    }

    #[test]
    fn given_normals_are_used() {
        let mut c = plane_model();
        c.normals = Some(vec![[0.0, 0.0, -2.0]; c.len()]);
        let m = FusionModel::new(&c, FusionParams::default()).unwrap();
        let f = m.fuse([500_002.0, 4_000_002.0, 10.3]).unwrap();
        assert!((f.distance + 0.3).abs() < 1e-3, "{f:?}");
    }

    #[test]
    fn bad_input_is_an_error() {
        let c = PointCloud::from_positions(vec![[0.0; 3]; 3]);
        assert_eq!(
            FusionModel::new(&c, FusionParams::default()).unwrap_err(),
            FusionError::EmptyModel(3)
        );
        let p = FusionParams { max_distance: -1.0, ..Default::default() };
        assert!(FusionModel::new(&plane_model(), p).is_err());
    }

    #[test]
    fn corrections_apply_from_their_time_on() {
        let mk = |t: i64, accepted: bool, dx: f64| {
            serde_json::json!({"time_utc_ns": t, "accepted": accepted, "state": "tracking",
                "transform": [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]})
        };
        let cs: Vec<Correction> = [mk(20, true, 2.0), mk(10, true, 1.0), mk(15, false, 9.0)]
            .iter()
            .map(|v| parse_correction(v).unwrap())
            .collect();
        let track = CorrectionTrack::new(&cs);
        assert_eq!(track.len(), 2);
        assert!(track.at(9).is_none());
        assert_eq!(track.at(10).unwrap()[0][3], 1.0);
        assert_eq!(track.at(19).unwrap()[0][3], 1.0);
        assert_eq!(track.at(25).unwrap()[0][3], 2.0);
        let bad = serde_json::json!({"time_utc_ns": 1, "accepted": true, "transform": [1.0]});
        assert!(parse_correction(&bad).unwrap_err().contains("transform"));
        let rejected = serde_json::json!({"time_utc_ns": 1, "accepted": false, "transform": null});
        assert_eq!(parse_correction(&rejected).unwrap().transform, crate::transform::IDENTITY);
        assert!(parse_correction(&serde_json::json!({})).unwrap_err().contains("time_utc_ns"));
    }

    #[test]
    fn corrections_are_carried_forward_at_their_drift_up_to_the_cap() {
        let mut v = serde_json::json!({"time_utc_ns": 1_000_000_000i64, "accepted": true,
            "transform": [1.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            "drift_mps": [0.01, -0.02, 0.0], "max_extrapolation_s": 10.0});
        let cs = [parse_correction(&v).unwrap()];
        let track = CorrectionTrack::new(&cs);
        let at = |s: f64| track.at((s * 1e9) as i64).unwrap();
        assert_eq!(at(1.0)[0][3], 0.5);
        assert!((at(3.0)[0][3] - 0.52).abs() < 1e-12 && (at(3.0)[1][3] + 0.04).abs() < 1e-12);
        // Past the cap the correction stays where the cap left it.
        assert!((at(100.0)[0][3] - 0.6).abs() < 1e-12, "{:?}", at(100.0));
        v["drift_mps"] = serde_json::json!([0.1]);
        assert!(parse_correction(&v).unwrap_err().contains("drift_mps"));
        v["drift_mps"] = serde_json::json!([0.1, 0.0, "x"]);
        assert!(parse_correction(&v).unwrap_err().contains("drift_mps[2]"));
    }

    #[test]
    fn a_finished_log_carries_the_latest_update_within_the_look_ahead_back() {
        let mk = |t: i64, dx: f64| {
            serde_json::json!({"time_utc_ns": t, "accepted": true, "state": "tracking",
                "transform": [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                "drift_mps": [0.1, 0.0, 0.0], "max_extrapolation_s": 10.0})
        };
        let s = 1_000_000_000i64;
        let look = LookAhead::service_default();
        assert_eq!(look.wait_ns(Some(0), s), 3 * s, "the service's fused_lag_s");
        assert_eq!(look.wait_ns(Some(0), 4 * s), 6 * s, "and fused_return_wait_s");
        // Every half second from 10 s, then a gap to 30 s.
        let mut cs: Vec<Correction> = (0..=8)
            .map(|k| parse_correction(&mk(10 * s + k * s / 2, 1.0 + 0.01 * k as f64)).unwrap())
            .collect();
        cs.push(parse_correction(&mk(30 * s, 3.0)).unwrap());
        let track = CorrectionTrack::new(&cs);
        let east = |t: i64| track.smoothed_at(t).unwrap()[0][3];
        assert!(track.smoothed_at(10 * s - 1).is_none());
        // 10.25 s: the update at 13 s (the latest within 3 s after), 2.75 s back.
        assert!((east(10 * s + s / 4) - (1.06 - 0.275)).abs() < 1e-12, "{}", east(10 * s + s / 4));
        // An update at the ping is carried back from a later one too.
        assert!((east(13 * s + s / 2) - 1.03).abs() < 1e-12, "{}", east(13 * s + s / 2));
        // 14.5 s: nothing within 3 s, the update before 0.5 s old: the gap's
        // nearer side, the update at 14 s carried forward.
        assert!((east(14 * s + s / 2) - 1.13).abs() < 1e-12, "{}", east(14 * s + s / 2));
        // 25 s: the update before is old, so 6 s ahead: the one at 30 s, carried back.
        assert!((east(25 * s) - 2.5).abs() < 1e-12, "{}", east(25 * s));
        // 20 s: beyond any look-ahead, the nearer side of the gap, carried.
        assert!((east(20 * s) - 1.68).abs() < 1e-12, "{}", east(20 * s));
        assert!((east(23 * s) - 2.3).abs() < 1e-12, "{}", east(23 * s));
        // After the last, carried forward at its rate as on board.
        assert_eq!(track.smoothed_at(35 * s), track.at(35 * s));
        assert!((east(35 * s) - 3.5).abs() < 1e-12);
        // Two updates at one time: the later in the log.
        let twins: Vec<Correction> = [mk(10 * s, 1.0), mk(11 * s, 2.0), mk(11 * s, 4.0)]
            .iter()
            .map(|v| parse_correction(v).unwrap())
            .collect();
        let track = CorrectionTrack::new(&twins);
        assert!((track.smoothed_at(10 * s).unwrap()[0][3] - 3.9).abs() < 1e-12);
    }

    #[test]
    fn a_finished_log_never_carries_an_update_back_across_a_loss() {
        let mk = |t: i64, accepted: bool, state: &str, dx: f64| {
            serde_json::json!({"time_utc_ns": t, "accepted": accepted, "state": state,
                "transform": [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                "drift_mps": [0.1, 0.0, 0.0], "max_extrapolation_s": 10.0})
        };
        let s = 1_000_000_000i64;
        // Tracking at 10 s, a rejection that keeps tracking, the model lost
        // at 11 s and found again at 12.5 s with a correction far from the
        // first (the navigation jumped); then lost for minutes, back at 200 s.
        let cs: Vec<Correction> = [
            mk(10 * s, true, "tracking", 1.0),
            mk(10 * s + s / 2, false, "tracking", 9.0),
            mk(11 * s, false, "lost", 0.0),
            mk(12 * s + s / 2, true, "tracking", 9.0),
            mk(30 * s, false, "lost", 0.0),
            mk(200 * s, true, "tracking", 8.0),
            mk(201 * s, true, "tracking", 8.2),
        ]
        .iter()
        .map(|v| parse_correction(v).unwrap())
        .collect();
        let track = CorrectionTrack::new(&cs);
        assert_eq!(track.len(), 4);
        let east = |t: i64| track.smoothed_at(t).unwrap()[0][3];
        // Nearer the update before the loss: it, carried forward (at most 10 s).
        assert!((east(11 * s) - 1.1).abs() < 1e-12, "{}", east(11 * s));
        assert!((east(100 * s) - 10.0).abs() < 1e-12, "{}", east(100 * s));
        // Nearer the side after: its latest update within the look-ahead,
        // carried back at its rate (at most 10 s).
        assert!((east(12 * s) - 8.95).abs() < 1e-12, "{}", east(12 * s));
        assert!((east(198 * s) - 7.9).abs() < 1e-12, "{}", east(198 * s));
        assert!((east(200 * s + s / 2) - 8.15).abs() < 1e-12);
        // Beyond the look-ahead: the nearer side's own update.
        assert!((east(150 * s) - 7.0).abs() < 1e-12, "{}", east(150 * s));
        // Without the rejected and lost updates the log cannot tell: 11 s
        // takes the update after the jump.
        let accepted: Vec<Correction> = cs.iter().filter(|c| c.accepted).cloned().collect();
        let blind = CorrectionTrack::new(&accepted);
        assert!((blind.smoothed_at(11 * s).unwrap()[0][3] - 8.85).abs() < 1e-9);
    }

    #[test]
    fn log_times_at_the_ends_of_the_clock_carry_without_overflow() {
        let v = serde_json::json!({"time_utc_ns": i64::MIN + 1, "accepted": true,
            "state": "tracking",
            "transform": [1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            "drift_mps": [0.1, 0.0, 0.0], "max_extrapolation_s": 10.0});
        let track = CorrectionTrack::new(&[parse_correction(&v).unwrap()]);
        // A garbage time far after the only update: carried the limit, no more.
        let east = track.smoothed_at(i64::MAX).unwrap()[0][3];
        assert!((east - 2.0).abs() < 1e-12, "{east}");
    }

    #[test]
    fn deterministic() {
        let c = plane_model();
        let q: Vec<[f64; 3]> =
            (0..100).map(|i| [500_000.0 + i as f64 * 0.037, 4_000_001.0, 10.1]).collect();
        let a = FusionModel::new(&c, FusionParams::default()).unwrap().fuse_all(&q);
        let b = FusionModel::new(&c, FusionParams::default()).unwrap().fuse_all(&q);
        assert_eq!(a, b);
    }

    #[test]
    fn fuse_all_is_bit_identical_on_any_thread_count() {
        let c = plane_model();
        let model = FusionModel::new(&c, FusionParams::default()).unwrap();
        // A full run and a short last one; misses (None) among the hits.
        let q: Vec<[f64; 3]> = (0..FUSE_RUN + 777)
            .map(|i| {
                let f = i as f64;
                [
                    500_000.0 + (f * 0.37) % 2.0,
                    4_000_000.0 + (f * 0.011) % 2.0,
                    10.0 + (f % 7.0) * 0.3,
                ]
            })
            .collect();
        let one: Vec<_> = q.iter().map(|p| model.fuse(*p)).collect();
        assert!(one.iter().any(Option::is_some) && one.iter().any(Option::is_none));
        let bits = |v: &[Option<Fused>]| format!("{v:?}");
        for threads in [1, 2, 8] {
            assert_eq!(bits(&model.fuse_all_with(&q, threads)), bits(&one), "{threads} threads");
        }
    }
}
