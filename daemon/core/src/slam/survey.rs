//! The survey's SLAM state fed one filtered swath at a time: submaps
//! built, each new one registered to the older ones it overlaps, the graph
//! solved. A caller runs it off the ping path (its own thread); nothing
//! here waits on anything.

use super::closure::{self, Rejection};
use super::graph::{PoseGraph, SolveReport};
use super::params::SlamParams;
use super::submap::{Submap, SubmapBuilder, shared_cells};
use crate::sounding::Swath;
use nalgebra::{Vector2, Vector3};

/// What the graph holds so far: health's `registration` answer.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SlamCounts {
    pub submaps: usize,
    pub closures_accepted: usize,
    pub closures_rejected: usize,
    /// Of the rejected: registered but left no direction constrained.
    pub closures_degenerate: usize,
    /// Registered closures that constrain the horizontal in one direction
    /// only, held out of the graph until enough new submaps have given
    /// them (`SlamParams::min_partial_closures`): neither accepted nor
    /// rejected yet.
    pub closures_held: usize,
    /// Submaps dropped because their time was not after the previous
    /// one's (the swaths' clock went back): the graph's nodes stay in
    /// time order, which its odometry and interpolation need.
    pub submaps_out_of_order: usize,
    pub last_solve: SolveReport,
}

/// What one new submap brought.
#[derive(Debug, Clone, PartialEq)]
pub struct SlamUpdate {
    pub submap: u32,
    pub accepted: Vec<closure::Closure>,
    pub rejected: Vec<(u32, Rejection)>,
    pub solve: SolveReport,
}

#[derive(Debug, Default)]
pub struct SlamSurvey {
    params: SlamParams,
    builder: SubmapBuilder,
    submaps: Vec<Submap>,
    graph: PoseGraph,
    counts: SlamCounts,
    /// The one horizontal direction closures that do not constrain both
    /// may constrain (see [`super::information::align`]).
    site_direction: Option<Vector2<f64>>,
    /// Closures that constrain the horizontal in part, held out of the
    /// graph until `min_partial_closures` new submaps have given them; from
    /// then on (`corroborated`) they go straight in.
    held: Vec<closure::Closure>,
    corroborated: bool,
}

impl SlamSurvey {
    pub fn new(params: SlamParams) -> Self {
        SlamSurvey { params, ..Default::default() }
    }

    /// Adds one filtered swath; when it completes a submap, that submap is
    /// registered and the graph solved.
    pub fn push(&mut self, swath: &Swath) -> Option<SlamUpdate> {
        let submap = self.builder.push(swath, &self.params)?;
        self.add(submap)
    }

    /// Closes the last submap (the end of the survey or of a replay).
    pub fn finish(&mut self) -> Option<SlamUpdate> {
        let submap = self.builder.finish(&self.params)?;
        self.add(submap)
    }

    fn add(&mut self, mut submap: Submap) -> Option<SlamUpdate> {
        if self.graph.last_time_ns().is_some_and(|t| submap.centre_ns <= t) {
            self.counts.submaps_out_of_order += 1;
            return None;
        }
        let k = self.graph.add_node(submap.centre_ns, &self.params.drift);
        // The graph's node and the submap's place in `submaps` are one index.
        submap.index = k;
        let mut update = SlamUpdate {
            submap: k,
            accepted: Vec::new(),
            rejected: Vec::new(),
            solve: SolveReport::default(),
        };
        for old in self.candidates(&submap) {
            let Some(prev) = self.submaps.get(old as usize) else { continue };
            let guess = match (self.graph.correction(k), self.graph.correction(old)) {
                (Some(a), Some(b)) => a - b,
                _ => Vector3::zeros(),
            };
            let registered = closure::register(prev, &submap, &guess, &self.params)
                .and_then(|c| c.aligned(&mut self.site_direction, &self.params));
            match registered {
                Ok(c) => {
                    let partial = c.constrained < 3
                        && c.information.fixed_view::<2, 3>(0, 0).iter().any(|v| *v != 0.0);
                    let ready = if partial && !self.corroborated {
                        self.held.push(c);
                        // From distinct new submaps: one registered against
                        // several old ones brings its own navigation error
                        // to each, and so corroborates nothing.
                        let mut sources: Vec<u32> = self.held.iter().map(|c| c.new).collect();
                        sources.dedup();
                        self.corroborated = sources.len() >= self.params.min_partial_closures;
                        if self.corroborated { std::mem::take(&mut self.held) } else { Vec::new() }
                    } else {
                        vec![c]
                    };
                    for c in ready {
                        self.graph.add_closure(c.old, c.new, &c.shift, &c.information);
                        update.accepted.push(c);
                    }
                }
                Err(why) => update.rejected.push((old, why)),
            }
        }
        self.submaps.push(submap);
        update.solve =
            self.graph.solve(self.params.solve_tolerance, self.params.max_solve_iterations);
        self.counts.submaps = self.submaps.len();
        self.counts.closures_accepted += update.accepted.len();
        self.counts.closures_rejected += update.rejected.len();
        self.counts.closures_degenerate +=
            update.rejected.iter().filter(|(_, w)| *w == Rejection::Degenerate).count();
        self.counts.closures_held = self.held.len();
        self.counts.last_solve = update.solve;
        Some(update)
    }

    /// Older submaps sharing enough of the new one's footprint, most shared
    /// first (ties: the older first), at most `max_closures_per_submap`.
    fn candidates(&self, new: &Submap) -> Vec<u32> {
        let straight = |s: &Submap| s.turn_deg <= self.params.max_turn_deg;
        if !straight(new) {
            return Vec::new();
        }
        let mut found: Vec<(usize, u32)> = self
            .submaps
            .iter()
            .filter(|s| new.index.saturating_sub(s.index) >= self.params.min_separation)
            .filter(|s| straight(s))
            .map(|s| (shared_cells(&s.footprint, &new.footprint), s.index))
            .filter(|&(n, _)| n >= self.params.min_overlap_cells)
            .collect();
        found.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        found.truncate(self.params.max_closures_per_submap);
        found.into_iter().map(|(_, i)| i).collect()
    }

    /// The correction to add to a sounding navigated at `time_ns` (east,
    /// north, up), from the graph's current estimate.
    pub fn correction_at(&self, time_ns: i64) -> Option<Vector3<f64>> {
        self.graph.correction_at(time_ns)
    }

    pub fn counts(&self) -> SlamCounts {
        self.counts
    }

    pub fn submaps(&self) -> &[Submap] {
        &self.submaps
    }

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    /// Bytes held by the submaps and the graph.
    pub fn bytes(&self) -> usize {
        self.submaps.iter().map(Submap::bytes).sum::<usize>() + self.graph.bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn swath(t: f64, north: f64) -> Swath {
        Swath::across_track(t, north, |east| {
            40.0 + 0.05 * (east * 3.0).sin() + 0.05 * (north * 2.0).cos()
        })
    }

    #[test]
    fn a_clock_that_goes_back_drops_the_submap_not_the_graph_order() {
        let mut slam = SlamSurvey::new(SlamParams::default());
        let mut times = Vec::new();
        // 1.5 m/s at 20 Hz; after 15 s the clock jumps back 10 s and goes on.
        let clock = |i: usize| i as f64 * 0.05 - if i < 300 { 0.0 } else { 10.0 };
        for (i, t) in (0..600).map(|i| (i, clock(i))) {
            if slam.push(&swath(t, i as f64 * 0.075)).is_some() {
                times.push(slam.graph().last_time_ns());
            }
        }
        let counts = slam.counts();
        assert!(counts.submaps_out_of_order > 0, "{counts:?}");
        assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
        assert_eq!(slam.submaps().len(), slam.graph().len());
        for (k, s) in slam.submaps().iter().enumerate() {
            assert_eq!(s.index as usize, k);
        }
    }

    #[test]
    fn closures_held_for_corroboration_are_counted() {
        let mut slam = SlamSurvey::new(SlamParams::default());
        // Sand ripples with their crests running north, 0.9 m apart: across
        // them (east) closures constrain the horizontal, along them not.
        let ripples = |east: f64| 40.0 + 0.04 * (std::f64::consts::TAU * east / 0.9).sin();
        // 1.5 m/s at 20 Hz: 40 m north, then back down the same line.
        let (out, back) = (533, 533);
        let north = |i: usize| if i < out { i } else { 2 * out - i } as f64 * 0.075;
        let mut held_seen = 0;
        for i in 0..out + back {
            if slam.push(&Swath::across_track(i as f64 * 0.05, north(i), ripples)).is_some() {
                let counts = slam.counts();
                // Every closure the graph holds is counted accepted.
                assert_eq!(counts.closures_accepted, slam.graph().closures(), "{counts:?}");
                held_seen = held_seen.max(counts.closures_held);
            }
        }
        // The first return submaps' closures waited for corroboration, and
        // were counted while they did.
        assert!(held_seen > 0, "{:?}", slam.counts());
        let counts = slam.counts();
        assert_eq!(counts.closures_held, 0, "{counts:?}");
        assert!(counts.closures_accepted >= held_seen, "{counts:?}");
    }
}
