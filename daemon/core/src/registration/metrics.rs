//! The cloud-to-cloud numbers surveyors quote, computed on every sounding
//! (not the downsampled copy) against the model surface.
//!
//! Distance of a sounding = |n · (p − q)| to the nearest model voxel
//! centroid q with normal n (a cloud-to-surface distance, like
//! CloudCompare's C2M, which does not grow with the model's voxel size).

use super::icp::{Pose, Target};
use serde::Serialize;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Correspondences / soundings (Open3D's fitness).
    pub fitness: f64,
    /// RMS distance over correspondences.
    pub inlier_rmse: f64,
    /// Soundings within `threshold` of the model surface.
    pub correspondences: usize,
    /// The correspondence distance used, metres.
    pub threshold: f64,
    /// Soundings over the model (nearest model point within `footprint`).
    pub overlapping: usize,
    /// Distance over which a sounding counts as over the model, metres.
    pub footprint: f64,
    /// RMS, mean and standard deviation of distances of overlapping soundings.
    pub rmse: f64,
    pub mean_distance: f64,
    pub std_distance: f64,
    /// Soundings over the model within one voxel of its surface (the acceptance test).
    pub within_voxel: usize,
    /// Soundings evaluated.
    pub soundings: usize,
}

/// Soundings per task: a cloud no larger than this (an on-board update's,
/// a candidate's check) is measured on the calling thread alone; a larger
/// one (an offline survey) goes to the cores in runs of this length, summed
/// in run order, so the figures are bit-identical on any number of cores.
const CHUNK: usize = 65_536;

/// Sums over one run of soundings.
#[derive(Default)]
struct Sums {
    overlapping: usize,
    within_voxel: usize,
    correspondences: usize,
    in_sq: f64,
    sum: f64,
    sq: f64,
}

pub fn evaluate(
    source: &[[f32; 3]],
    target: &Target,
    pose: &Pose,
    threshold: f64,
    footprint: f64,
    voxel: f64,
) -> Metrics {
    let mut m = Metrics { threshold, footprint, soundings: source.len(), ..Default::default() };
    let run = |part: &[[f32; 3]]| sums(part, target, pose, threshold, footprint, voxel);
    let s = if source.len() <= CHUNK {
        run(source)
    } else {
        super::par::map_chunks(source, CHUNK, run).into_iter().fold(Sums::default(), |mut a, b| {
            a.overlapping += b.overlapping;
            a.within_voxel += b.within_voxel;
            a.correspondences += b.correspondences;
            a.in_sq += b.in_sq;
            a.sum += b.sum;
            a.sq += b.sq;
            a
        })
    };
    m.overlapping = s.overlapping;
    m.within_voxel = s.within_voxel;
    m.correspondences = s.correspondences;
    if m.soundings > 0 {
        m.fitness = m.correspondences as f64 / m.soundings as f64;
    }
    if m.correspondences > 0 {
        m.inlier_rmse = (s.in_sq / m.correspondences as f64).sqrt();
    }
    if m.overlapping > 0 {
        let n = m.overlapping as f64;
        m.rmse = (s.sq / n).sqrt();
        m.mean_distance = s.sum / n;
        m.std_distance = (s.sq / n - m.mean_distance * m.mean_distance).max(0.0).sqrt();
    }
    m
}

fn sums(
    source: &[[f32; 3]],
    target: &Target,
    pose: &Pose,
    threshold: f64,
    footprint: f64,
    voxel: f64,
) -> Sums {
    let mut s = Sums::default();
    let (t2, f2) = ((threshold * threshold) as f32, (footprint * footprint) as f32);
    for sp in source {
        let p = pose.apply(sp);
        let Some((i, d2)) = target.nearest(&p) else { continue };
        if d2 > f2 {
            continue;
        }
        let (Some(q), Some(n)) = (target.points.get(i), target.normals.get(i)) else { continue };
        let d = ((p.x - q[0] as f64) * n[0] as f64
            + (p.y - q[1] as f64) * n[1] as f64
            + (p.z - q[2] as f64) * n[2] as f64)
            .abs();
        s.overlapping += 1;
        if d <= voxel {
            s.within_voxel += 1;
        }
        s.sum += d;
        s.sq += d * d;
        if d2 <= t2 && d <= threshold {
            s.correspondences += 1;
            s.in_sq += d * d;
        }
    }
    s
}
