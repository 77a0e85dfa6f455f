//! The survey's SLAM state fed one filtered swath at a time: submaps
//! built, each new one registered to the older ones it overlaps, the graph
//! solved. A caller runs it off the ping path (its own thread); nothing
//! here waits on anything.

use super::closure::{self, Rejection};
use super::graph::{PoseGraph, SolveReport};
use super::params::SlamParams;
use super::submap::{Submap, SubmapBuilder, shared_cells};
use crate::sounding::Swath;
use nalgebra::Vector3;

/// What the graph holds so far: health's `registration` answer.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SlamCounts {
    pub submaps: usize,
    pub closures_accepted: usize,
    pub closures_rejected: usize,
    /// Of the rejected: registered but left no direction constrained.
    pub closures_degenerate: usize,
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
}

impl SlamSurvey {
    pub fn new(params: SlamParams) -> Self {
        SlamSurvey { params, ..Default::default() }
    }

    /// Adds one filtered swath; when it completes a submap, that submap is
    /// registered and the graph solved.
    pub fn push(&mut self, swath: &Swath) -> Option<SlamUpdate> {
        let submap = self.builder.push(swath, &self.params)?;
        Some(self.add(submap))
    }

    /// Closes the last submap (the end of the survey or of a replay).
    pub fn finish(&mut self) -> Option<SlamUpdate> {
        let submap = self.builder.finish(&self.params)?;
        Some(self.add(submap))
    }

    fn add(&mut self, submap: Submap) -> SlamUpdate {
        let k = self.graph.add_node(submap.centre_ns, &self.params.drift);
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
            match closure::register(prev, &submap, &guess, &self.params) {
                Ok(c) => {
                    self.graph.add_closure(c.old, c.new, &c.shift, &c.information);
                    update.accepted.push(c);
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
        self.counts.last_solve = update.solve;
        update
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
