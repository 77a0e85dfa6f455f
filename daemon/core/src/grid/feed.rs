//! The two kinds of input a surface is built from, as `seafuse grid` and
//! `seafuse.grid` (Python) both take them: a processed log's swaths,
//! corrected by its registration track, and a sounding file written by
//! `seafuse export`. Here so that the command line and the Python package
//! apply the same rules (which soundings count, which correction a ping
//! gets) rather than two copies that could drift apart.

use super::SurfaceGrid;
use crate::cloud::PointCloud;
use crate::onboard::timeline::CorrectionTrack;
use crate::registration::transform_point;
use crate::sounding::Swath;

/// Source code of a photogrammetry point in a fused cloud (`source` attribute).
const PHOTOGRAMMETRY: f64 = 2.0;

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FeedError {
    #[error(
        "no `uncertainty` attribute; the grid weighs each sounding by its TPU (write the file with `seafuse export`)"
    )]
    NoUncertainty,
}

impl SurfaceGrid {
    /// Adds a swath's accepted soundings, corrected by the track's smoothed
    /// transform at the ping (as navigated where the track has none).
    pub fn add_corrected_swath(&mut self, swath: &Swath, track: &CorrectionTrack) {
        match track.smoothed_at(swath.time_utc_ns) {
            Some(t) => self.add_swath(swath, |p| transform_point(&t, p)),
            None => self.add_swath(swath, |p| p),
        }
    }

    /// Adds a fused cloud's accepted multibeam soundings: flagged soundings
    /// and photogrammetry points (which `seafuse export` writes beside the
    /// soundings) are left out. The cloud must carry `uncertainty`, the
    /// weight of each sounding in its cell.
    pub fn add_cloud(&mut self, c: &PointCloud) -> Result<(), FeedError> {
        let sigma = c.attribute("uncertainty").ok_or(FeedError::NoUncertainty)?;
        let flags = c.attribute("flags");
        let source = c.attribute("source");
        for (i, p) in c.positions.iter().enumerate() {
            let flagged = flags.and_then(|a| a.values.get(i)).is_some_and(|f| *f != 0.0);
            let photogrammetry =
                source.and_then(|a| a.values.get(i)).is_some_and(|s| *s == PHOTOGRAMMETRY);
            if !flagged && !photogrammetry {
                self.add(p[0], p[1], p[2], sigma.values.get(i).copied().unwrap_or(f64::NAN));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::ScalarKind;

    #[test]
    fn a_cloud_without_uncertainty_is_refused() {
        let mut g = SurfaceGrid::new(1.0).unwrap();
        let c = PointCloud::from_positions(vec![[0.5, 0.5, -10.0]]);
        assert_eq!(g.add_cloud(&c), Err(FeedError::NoUncertainty));
        assert_eq!(g.soundings(), (0, 0));
    }

    #[test]
    fn flagged_soundings_and_model_points_are_left_out() {
        let mut g = SurfaceGrid::new(1.0).unwrap();
        let mut c = PointCloud::from_positions(vec![[0.5, 0.5, -10.0]; 3]);
        c.set_attribute("uncertainty", ScalarKind::F32, vec![0.1; 3]).unwrap();
        c.set_attribute("flags", ScalarKind::U16, vec![0.0, 4.0, 0.0]).unwrap();
        c.set_attribute("source", ScalarKind::U8, vec![1.0, 1.0, 2.0]).unwrap();
        g.add_cloud(&c).unwrap();
        assert_eq!(g.soundings(), (1, 0));
    }
}
